"""The browser view's data: one JSON-ready snapshot of a run (pure: no I/O, no clocks).

Everything comes from what the ground already keeps (`VehicleState`, the outcomes, the
route, the DNN stage's report object), so the live view, the replay and `report.json` show
the same numbers. DNN vehicles are 0-based on the bus; the snapshot names every vehicle by
its MAVLink sysid (index + 1), so the map, the vehicle rows and the task rows agree.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from swarmctl.flight.controller import (
    ControllerConfig,
    FlightRecord,
    VehicleOutcome,
    vehicle_status,
)
from swarmctl.flight.state import TrackPoint, VehicleState
from swarmctl.mission.route import Route
from swarmctl.mission.upload import UploadPlan

SCHEMA = 1
TRACK_POINTS = 120
"""At most this many points of one vehicle's track per snapshot, to the metre ..."""
TRACK_BUDGET = 3000
"""... and at most about this many over the whole swarm (46 a vehicle at N = 64): a snapshot
of 64 vehicles, 200 targets and 400 tasks stays under 200 KiB."""
STALE_S = 1.5
"""Wall seconds without MAVLink after which a vehicle's link shows as stale."""
SILENCE_S = ControllerConfig.silence_timeout_s
"""Wall seconds without MAVLink after which a vehicle shows as lost: the controller's own
`silence_timeout_s`, so the view says lost no later than the report will."""


@dataclass(frozen=True)
class RunState:
    """The parts of a run the view draws: a `FlightRecord`'s, so a replay can build one from
    a run's files without the mission file."""

    name: str
    route: Route
    plans: Sequence[UploadPlan]
    states: Mapping[int, VehicleState]
    outcomes: Mapping[int, VehicleOutcome]
    start_sim_s: float | None

    @classmethod
    def of(cls, record: FlightRecord) -> RunState:
        return cls(record.mission.name, record.route, record.plans, record.states,
                   record.outcomes, record.start_sim_s)

    @property
    def leader(self) -> int:
        return self.plans[0].sysid


def snapshot(run: RunState, dnn: Mapping[str, Any] | None, now: float, ended: bool = False,
             policy_version: int | None = None) -> dict[str, Any]:
    """The view's document at wall time `now` (the clock the states were fed with).

    `dnn` is the DNN stage's report object (`DnnStage.summary()`, or `report.json`'s `dnn`);
    `policy_version` the version the leader runs now, when known (a swap shows before the
    next decision)."""
    leader = run.states[run.leader]
    t_s = None
    if run.start_sim_s is not None and (sim := leader.sim_now(now)) is not None:
        t_s = _round(max(0.0, sim - run.start_sim_s), 1)
    stops = _stops(run)
    bus_down = _bus_down(dnn)
    points = max(2, min(TRACK_POINTS, TRACK_BUDGET // len(run.plans)))
    vehicles = [_vehicle(run, plan, bus_down, now, points) for plan in run.plans]
    return {
        "schema": SCHEMA,
        "mission": run.name,
        "state": "ended" if ended else ("flying" if leader.started else "waiting"),
        "t_s": t_s,
        "progress": {
            "targets_reached": sum(s["reached_s"] is not None for s in stops),
            "targets": len(stops),
            "items_reached": sum(v["items_reached"] for v in vehicles),
            "items": sum(v["items"] for v in vehicles),
            "vehicles_done": sum(v["status"] == "completed" for v in vehicles),
            "vehicles_lost": sum(v["lost"] for v in vehicles),
        },
        "route": {"home": [0.0, 0.0], "stops": stops},
        "vehicles": vehicles,
        "dnn": None if dnn is None else _dnn(dnn, policy_version),
    }


def _round(x: float, digits: int) -> float:
    return round(x, digits) + 0.0  # no -0.0 in the JSON


def _stops(run: RunState) -> list[dict[str, Any]]:
    """The route in visit order; `reached_s` from the leader's own progress."""
    leader = run.states[run.leader]
    seq_of = {target: seq for seq, target in run.plans[0].target_seqs}
    rows = []
    for order, stop in enumerate(run.route.stops, start=1):
        hit = leader.reached.get(seq_of.get(stop.id, -1))
        reached = (None if hit is None or run.start_sim_s is None
                   else _round(max(0.0, hit.sim_s - run.start_sim_s), 1))
        rows.append({"id": stop.id, "order": order, "east_m": _round(stop.east_m, 1),
                     "north_m": _round(stop.north_m, 1), "task_gb": stop.task_gb,
                     "reached_s": reached})
    return rows


def _bus_down(dnn: Mapping[str, Any] | None) -> set[int] | None:
    """Sysids whose last bus event is `left` (their liveliness token is gone); None: no bus."""
    if dnn is None:
        return None
    last: dict[int, str] = {}
    for event in dnn["vehicle_events"]:
        last[int(event["vehicle"]) + 1] = event["event"]
    return {sysid for sysid, event in last.items() if event == "left"}


def _link(state: VehicleState, outcome: VehicleOutcome | None,
          now: float) -> tuple[str, float | None]:
    """(ok | stale | lost | none, wall seconds since last heard)."""
    heard = state.last_heard_wall
    ago = None if heard is None else max(0.0, now - heard)
    if outcome is not None and outcome.status == "lost":
        return "lost", ago
    if ago is None:
        return "none", None
    if ago > SILENCE_S and outcome is None:
        return "lost", ago
    return ("stale" if ago > STALE_S else "ok"), ago


def _vehicle(run: RunState, plan: UploadPlan, bus_down: set[int] | None, now: float,
             points: int) -> dict[str, Any]:
    """One vehicle's row; `bus_down` is None for a run without a DNN stage (no bus)."""
    state = run.states[plan.sysid]
    outcome = run.outcomes.get(plan.sysid)
    link, ago = _link(state, outcome, now)
    pos = state.position
    status = vehicle_status(state, outcome)
    return {
        "sysid": plan.sysid,
        "role": "leader" if plan.sysid == run.leader else "follower",
        "east_m": None if pos is None else _round(pos.east_m, 1),
        "north_m": None if pos is None else _round(pos.north_m, 1),
        "up_m": None if pos is None else _round(pos.up_m, 1),
        "heading_deg": None if state.heading_deg is None else _round(state.heading_deg, 1),
        "mode": state.mode,
        "armed": state.armed,
        "battery_pct": state.battery_pct,
        "link": link,
        "heard_ago_s": None if ago is None else _round(ago, 1),
        "bus": None if bus_down is None else ("down" if plan.sysid in bus_down else "up"),
        "status": status,
        "reason": outcome.reason if outcome else None,
        "failsafe": state.failsafe,
        "lost": link == "lost",
        "target": plan.target_at(state.current_seq),
        "items_reached": state.items_reached,
        "items": len(state.flown_seqs),
        "track": _track(state.track, points),
    }


def _track(track: Sequence[TrackPoint], most: int) -> list[list[int]]:
    """Every k-th point and the last, at most `most` + 1, to the metre."""
    if not track:
        return []
    step = max(1, math.ceil(len(track) / most))
    points = list(track[::step])
    if points[-1] is not track[-1]:
        points.append(track[-1])
    return [[round(p.east_m), round(p.north_m)] for p in points]


def _stages(assignment: Mapping[str, Any]) -> list[dict[str, int]]:
    """Each stage's vehicle (sysid) and blocks (first, last]: the task's cut points."""
    cuts = list(assignment["split_points"])
    return [{"sysid": int(uav) + 1, "first": first, "last": last}
            for uav, first, last in zip(assignment["uavs"], [0, *cuts][:len(cuts)], cuts,
                                        strict=True)]


def _dnn(dnn: Mapping[str, Any], policy_version: int | None) -> dict[str, Any]:
    rows = [{
        "task": row["task"],
        "target": row["target"],
        "policy_version": row["policy_version"],
        "stages": _stages(row["ran"]),
        "planned": None if row["plan"] == row["ran"] else _stages(row["plan"]),
        "status": row["status"],
        "reassigned": row["reassigned"],
        "deadline_model_s": row["deadline_model_s"],
        "aoi_model_s": row["aoi_model_s"],
        "completed_model": row["completed_model"],
        "latency_wall_s": row["latency_wall_s"],
    } for row in dnn["per_task"]]
    swaps = [{"task": b["task"], "from": a["policy_version"], "to": b["policy_version"]}
             for a, b in zip(rows, rows[1:], strict=False)
             if a["policy_version"] != b["policy_version"]]
    decided = rows[-1]["policy_version"] if rows else None
    return {
        "model": dnn["model"],
        "policy": dnn["policy"],
        "learned_policy": dnn["learned_policy"],
        "not_learned_reason": dnn["not_learned_reason"],
        "policy_version": policy_version if policy_version is not None else decided,
        "policy_versions": dict(dnn["policy_versions"]),
        "swaps": swaps,
        "tasks": dnn["tasks"],
        "completed": dnn["completed"],
        "reassigned": dnn["reassigned"],
        "lost": dnn["lost"],
        "aoi_model_mean_s": dnn["aoi_model_mean_s"],
        "latency_wall_mean_s": dnn["latency_wall_mean_s"],
        "rows": rows,
    }
