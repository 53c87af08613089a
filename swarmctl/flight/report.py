"""report.json from a `FlightRecord` (pure: no I/O, no clocks).

Times are simulated seconds from the moment the mission was started (`reached_s`,
`duration_s`, `flight_time_s`); `wall_s` and `upload_s` are wall-clock seconds. Distances
are ground-track lengths in the mission's east/north frame, comparable with the planner's
`planned_distance_m` (a horizontal tour); climbs and descents are not in them. Energy and
battery are what each vehicle reports (BATTERY_STATUS, SYS_STATUS). The DNN stage's summary,
when the run had one, is the `dnn` object (docs/dnn-stage.md). `outcome` is the run's
result and the exit code `swarmctl run` ends with (`swarmctl.flight.outcome`); `preflight` what the
checks before arming found; `signing` whether the controller signed its MAVLink and how many
frames it dropped for want of a good signature.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NotRequired, TypedDict

from swarmctl.flight.controller import FlightRecord
from swarmctl.flight.outcome import OutcomeDict, TargetReach, VehicleStatus, outcome
from swarmctl.mission.builder import hold_time_s

if TYPE_CHECKING:
    from swarmctl.dnn.stage import DnnSummary

SCHEMA = 1


class VehicleRow(VehicleStatus):
    """One vehicle of report.json's `vehicles`."""

    role: str
    items_uploaded: int
    items_reached: int
    items_to_reach: int
    reached_inferred: int
    distance_m: float
    energy_j: float | None
    battery_end_pct: float | None
    failsafe: str | None
    flight_time_s: float | None
    upload_s: float | None
    formation_offset_m: list[float]


class TargetRow(TargetReach):
    """One target of report.json's `targets`."""

    task_gb: float
    hold_s: float


class Signing(TypedDict):
    signed: bool
    dropped: int


class Preflight(TypedDict):
    passed: bool
    forced: bool
    problems: dict[str, list[str]]


class _DnnPart(TypedDict, total=False):
    dnn: DnnSummary


class Report(TypedDict):
    """report.json (the module docstring says what each field measures)."""

    schema: int
    mission: str
    speedup: float | None
    interrupted: bool
    route: list[str]
    planned_distance_m: float
    flown_distance_m: float
    flown_over_planned: float | None
    duration_s: float | None
    wall_s: float
    upload_s: float
    signing: Signing
    vehicles: dict[str, VehicleRow]
    targets: list[TargetRow]
    dnn: NotRequired[DnnSummary]
    """The DNN stage's summary (docs/dnn-stage.md), when the run had one."""
    preflight: Preflight | None
    outcome: OutcomeDict


def _rel(sim_s: float | None, start: float | None) -> float | None:
    if sim_s is None or start is None:
        return None
    return round(sim_s - start, 3)


def vehicle_row(record: FlightRecord, sysid: int) -> VehicleRow:
    plan = next(p for p in record.plans if p.sysid == sysid)
    state = record.states[sysid]
    outcome = record.outcomes.get(sysid)
    flight = (state.landed_s - state.took_off_s
              if state.took_off_s is not None and state.landed_s is not None else None)
    upload = record.upload_s.get(sysid)
    return {
        "role": "leader" if sysid == record.leader else "follower",
        "status": outcome.status if outcome else "incomplete",
        "reason": outcome.reason if outcome else None,
        "items_uploaded": len(plan.items) if upload is not None else 0,
        "items_reached": state.items_reached,
        "items_to_reach": len(plan.flown_seqs),
        "reached_inferred": sum(r.inferred for r in state.reached.values()),
        "distance_m": round(state.ground_distance_m, 2),
        "energy_j": state.energy_j,
        "battery_end_pct": state.battery_pct,
        "failsafe": state.failsafe,
        "flight_time_s": round(flight, 3) if flight is not None else None,
        "upload_s": round(upload, 6) if upload is not None else None,
        "formation_offset_m": [plan.offset_east_m, plan.offset_north_m],
    }


def build_report(record: FlightRecord, speedup: float | None = None) -> Report:
    """The report document; `speedup` is recorded when the controller set it."""
    start = record.start_sim_s
    stops = {s.id: s for s in record.route.stops}
    reached = {t.target_id: t for t in record.targets}
    leader = record.states[record.leader]
    ends = [s.landed_s + record.clock_offsets_s.get(sysid, 0.0)
            for sysid, s in record.states.items() if s.landed_s is not None]
    planned = record.route.distance_m
    vehicles = {str(p.sysid): vehicle_row(record, p.sysid) for p in record.plans}
    targets: list[TargetRow] = [
        {"id": stop.id, "task_gb": stop.task_gb,
         "reached_s": _rel(reached[stop.id].sim_s, start) if stop.id in reached else None,
         "hold_s": hold_time_s(stop.hover_s)}
        for stop in stops.values()
    ]
    dnn: _DnnPart = {} if record.dnn is None else {"dnn": record.dnn}
    return {
        "schema": SCHEMA,
        "mission": record.mission.name,
        "speedup": speedup,
        "interrupted": record.interrupted,
        "route": list(record.route.sequence),
        "planned_distance_m": round(planned, 2),
        "flown_distance_m": round(leader.ground_distance_m, 2),
        "flown_over_planned": round(leader.ground_distance_m / planned, 5) if planned else None,
        "duration_s": _rel(max(ends), start) if ends else None,
        "wall_s": round(record.wall_s, 3),
        "upload_s": round(record.upload_wall_s, 6),
        "signing": {"signed": record.signed, "dropped": record.signing_dropped},
        "vehicles": vehicles,
        "targets": targets,
        **dnn,
        "preflight": None if record.preflight is None else {
            "passed": not record.preflight, "forced": record.forced,
            "problems": {str(s): why for s, why in sorted(record.preflight.items())}},
        "outcome": outcome(vehicles, targets, record.interrupted).to_dict(),
    }
