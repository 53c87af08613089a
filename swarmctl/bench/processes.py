"""`swarmctl bench processes`: `swarmctl run --processes` at N = 16, 32, 64 (docs/deploy.md)."""

from __future__ import annotations

import contextlib
import tempfile
from pathlib import Path

import click
from rich.table import Table

from swarmctl.console import make_console
from swarmctl.errors import UserError


def _cell(value: float | None, fmt: str = ".1f") -> str:
    return "-" if value is None else format(value, fmt)


@click.command("processes")
@click.option("--sizes", default="16,32,64", show_default=True,
              help="Comma-separated swarm sizes N to fly.")
@click.option("--speedup", type=click.FloatRange(1.0, 200.0), default=50.0,
              show_default=True)
@click.option("--timeout", "timeout_s", type=click.FloatRange(10.0, 7200.0), default=900.0,
              show_default=True, help="Seconds one run may take before it is stopped.")
@click.option("--work", type=click.Path(path_type=Path), default=None,
              help="Keep the missions, outputs and logs (stdoutN.log, stderrN.log) here "
              "(default: a temporary directory).")
@click.option("--json", "as_json", is_flag=True, help="Print the rows as JSON.")
def processes_bench(sizes: str, speedup: float, timeout_s: float, work: Path | None,
                    as_json: bool) -> None:
    """Fly a four-target mission with N vehicle processes per row: vehicles completed, DNN
    tasks lost, start-up time and PSS per vehicle process."""
    from swarmctl.bench.processes_pss import rows_as_json, run_one

    try:
        ns = [int(x) for x in sizes.split(",")]
    except ValueError:
        raise UserError(f"--sizes: expected comma-separated integers, got {sizes!r}") from None
    if not ns or any(not 2 <= n <= 250 for n in ns):
        raise UserError("--sizes: each N must be within [2, 250]")
    with (contextlib.nullcontext(str(work)) if work else
          tempfile.TemporaryDirectory(prefix="bench-processes-")) as tmp:
        base = Path(tmp)
        rows = []
        for n in ns:
            click.echo(f"N = {n} ...", err=True)
            rows.append(run_one(n, speedup, base, timeout_s))
    if as_json:
        click.echo(rows_as_json(rows))
        return
    table = Table(title=f"swarmctl bench processes: `swarmctl run --processes`, 4 targets, "
                  f"2 DNN tasks each, speed-up {speedup:g}")
    for col in ("N", "exit", "vehicles done", "tasks done", "lost", "startup s",
                "PSS/vehicle ready MB", "PSS/vehicle peak MB", "max MB", "fork server MB",
                "all peak MB", "wall s"):
        table.add_column(col, justify="right")
    table.caption = ("startup: fork server started to every vehicle ready; PSS from "
                     "/proc/PID/smaps_rollup; all: fork server + vehicles, summed per sample")
    for r in rows:
        table.add_row(str(r.vehicles), str(r.exit_code), f"{r.completed}/{r.vehicles}",
                      f"{r.tasks_completed}/{r.tasks}", str(r.lost), _cell(r.startup_s),
                      _cell(r.vehicle_pss_ready_mb, ".0f"), _cell(r.vehicle_pss_peak_mb, ".0f"),
                      _cell(r.vehicle_pss_max_mb, ".0f"), _cell(r.server_pss_mb, ".0f"),
                      _cell(r.total_pss_peak_mb, ".0f"), _cell(r.wall_s))
    make_console().print(table)


def register(app: click.Group, bench: click.Group) -> None:
    bench.add_command(processes_bench)
