"""What `swarmctl run` shows while it flies: a live table on a terminal, log lines otherwise."""

from __future__ import annotations

import time
from types import TracebackType

from rich.console import Console
from rich.live import Live
from rich.table import Table

from swarmctl.flight.controller import FlightRecord, vehicle_status


def vehicle_table(record: FlightRecord) -> Table:
    """Vehicles x (mode, target, items, battery, status) as the ground knows them now."""
    table = Table(title=f"{record.mission.name}: {len(record.plans)} vehicles", expand=False)
    for col in ("sysid", "mode", "armed", "target", "items", "battery %", "km", "status"):
        table.add_column(col, justify="right" if col not in ("mode", "status") else "left")
    for plan in record.plans:
        state = record.states[plan.sysid]
        outcome = record.outcomes.get(plan.sysid)
        target = plan.target_at(state.current_seq) or ""
        status = vehicle_status(state, outcome)
        if outcome and outcome.reason:
            status += f": {outcome.reason}"
        table.add_row(
            str(plan.sysid) + (" L" if plan.sysid == record.leader else ""), state.mode,
            "yes" if state.armed else "no", target,
            f"{state.items_reached}/{len(plan.flown_seqs)}",
            "" if state.battery_pct is None else f"{state.battery_pct:.0f}",
            f"{state.ground_distance_m / 1000:.2f}", status)
    return table


class LiveView:
    """Context manager: `line()` reports an event; `refresh()` redraws the table (terminal)."""

    def __init__(self, record: FlightRecord, console: Console | None = None):
        self.record = record
        self.console = console or Console()
        self._live: Live | None = None
        self._t0 = time.monotonic()

    def __enter__(self) -> LiveView:
        if self.console.is_terminal:
            self._live = Live(vehicle_table(self.record), console=self.console,
                              refresh_per_second=4, transient=False)
            self._live.__enter__()
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._live is not None:
            self._live.update(vehicle_table(self.record))
            self._live.__exit__(kind, exc, tb)

    def line(self, text: str) -> None:
        stamp = f"[{time.monotonic() - self._t0:7.2f} s]"
        self.console.print(f"{stamp} {text}", highlight=False, markup=False)

    def refresh(self) -> None:
        if self._live is not None:
            self._live.update(vehicle_table(self.record))
