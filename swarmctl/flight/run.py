"""One `swarmctl run`: plan, start the embedded vehicles (or attach), fly, write the outputs.

Shared by `swarmctl run` and `swarmctl bench run`. Ports: the embedded default picks free
UDP ports for the vehicles' offboard streams and the ground-station stream, so two runs (or
a `swarmctl sim` next to a run) never collide; `--vehicles-base-port` / `--gcs-port` pin
them. `--attach` listens where `swarmctl sim` sends by default: 14540+i and 14550.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from swarmctl.errors import UserError
from swarmctl.flight.controller import (
    Controller,
    ControllerConfig,
    FlightRecord,
    Notify,
    TargetHook,
)
from swarmctl.flight.preflight import Expected
from swarmctl.flight.report import Report, build_report
from swarmctl.mission.builder import build_missions, hold_time_s
from swarmctl.mission.files import Mission
from swarmctl.mission.flight_energy import flight_energy
from swarmctl.mission.route import Route
from swarmctl.mission.upload import upload_plans
from vehicles_sim import ports
from vehicles_sim.params import battery_params
from vehicles_sim.swarm import GCS_PORT, OFFBOARD_BASE_PORT

PARKING_SPACING_M = 5.0
"""Embedded vehicles stand this far apart on the ground, east of home, as `swarmctl sim`."""


@dataclass(frozen=True)
class RunOptions:
    speedup: float = 50.0
    attach: bool = False
    base_port: int | None = None
    gcs_port: int | None = None
    battery_wh: float | None = None
    """Battery of the embedded vehicles (None: the vehicle default)."""
    tlog: Path | None = None
    host: str = "127.0.0.1"
    force: bool = False
    """Fly even when the preflight fails (`--force`)."""
    signing_key: bytes | None = None
    """MAVLink 2 signing secret for the controller and the embedded vehicles."""


def planned_sim_s(route: Route) -> float:
    """Cruise plus holds of the planned tour, simulated seconds (climbs not counted)."""
    cruise = sum(leg.t_next_s for leg in route.legs)
    return cruise + sum(hold_time_s(s.hover_s) for s in route.stops)


def free_udp_port_block(count: int, host: str = "127.0.0.1") -> int:
    """`count` consecutive free UDP ports for the embedded vehicles (base + i), or a UserError."""
    try:
        return ports.free_udp_port_block(count, host)
    except OSError as exc:
        raise UserError(str(exc)) from None


def _ports(mission: Mission, opts: RunOptions) -> tuple[dict[int, int], int]:
    n = mission.swarm.vehicles
    if opts.attach:
        base = opts.base_port or OFFBOARD_BASE_PORT
        return {i + 1: base + i for i in range(n)}, opts.gcs_port or GCS_PORT
    base, gcs = listening_ports(n, opts)
    return {i + 1: base + i for i in range(n)}, gcs


def listening_ports(n: int, opts: RunOptions) -> tuple[int, int]:
    """The controller's (first vehicle port, ground port) for `n` vehicles: the ones pinned in
    `opts`, else free ones (the ground port right after the block when neither is pinned)."""
    base = opts.base_port or free_udp_port_block(n + 1, opts.host)
    return base, opts.gcs_port or (base + n if not opts.base_port
                                   else free_udp_port_block(1, opts.host))


async def execute(mission: Mission, route: Route, opts: RunOptions,
                  hooks: Sequence[TargetHook] = (), notify: Notify | None = None,
                  stop: asyncio.Event | None = None,
                  controller_ready: Callable[[Controller], None] | None = None
                  ) -> FlightRecord:
    """Fly `route` with the embedded vehicles (or attached ones) and return the record.

    `controller_ready` sees the controller before it flies (the live view reads its record).
    """
    from vehicles_sim.swarm import Swarm, SwarmConfig

    plans = upload_plans(build_missions(route, mission), route, mission)
    ports, gcs = _ports(mission, opts)
    sim_s = planned_sim_s(route)
    homes = {sysid: ((sysid - 1) * PARKING_SPACING_M, 0.0) for sysid in ports}
    config = ControllerConfig(
        ports, gcs, opts.host, tlog=opts.tlog,
        flight_timeout_s=30.0 + 3.0 * (sim_s + 600.0) / opts.speedup,
        preflight=Expected(homes, flight_energy(route, mission).energy_wh), force=opts.force,
        signing_key=opts.signing_key)
    controller = Controller(mission, route, plans, config, hooks, notify)
    if controller_ready is not None:
        controller_ready(controller)
    swarm = None
    if not opts.attach:
        o = mission.origin
        params = battery_params(opts.battery_wh) if opts.battery_wh else {}
        try:
            swarm = Swarm(SwarmConfig(
                vehicles=mission.swarm.vehicles, speedup=opts.speedup,
                home=(o.lat, o.lon, o.alt_m), spacing_m=PARKING_SPACING_M,
                offboard_base_port=ports[1],
                gcs_port=gcs, listen_base_port=0, params=params, host=opts.host,
                signing_key=opts.signing_key))
        except ValueError as exc:
            raise UserError(f"embedded vehicles: {exc}") from None
        try:
            swarm.start()
        except OSError as exc:
            raise UserError(f"cannot start the embedded vehicles ({exc})") from None
    try:
        return await controller.run(stop)
    except OSError as exc:
        raise UserError(f"cannot listen for the vehicles ({exc})") from None
    finally:
        if swarm is not None:
            swarm.stop()


def write_outputs(out: Path, record: FlightRecord, speedup: float) -> Report:
    """report.json and flight.png into `out` (the tlog was written during the flight)."""
    from swarmctl.atomic import replace_atomically
    from swarmctl.flight.plot import write_flight_png

    report = build_report(record, speedup)
    text = json.dumps(report, indent=2) + "\n"
    try:
        replace_atomically(out / "report.json", lambda tmp: tmp.write_text(text))
        replace_atomically(out / "flight.png", lambda tmp: write_flight_png(tmp, record))
    except OSError as exc:
        raise UserError(f"{out}: cannot write the report ({exc.strerror or exc})") from None
    return report
