"""What `swarmctl plan` writes: plan.json, route.png, mission.plan and mission.waypoints."""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import NotRequired, TypedDict

from swarmctl.mission.builder import build_missions
from swarmctl.mission.files import Mission
from swarmctl.mission.flight_energy import FlightEnergy
from swarmctl.mission.items import MissionItem
from swarmctl.mission.plan_files import Home, write_qgc_plan, write_wpl
from swarmctl.mission.route import Route
from swarmctl.mission.route_plot import write_route_png
from swarmctl.mission.upload import UploadPlan, upload_plan

FILES = ("plan.json", "route.png", "mission.plan", "mission.waypoints")


def gain_pct(route: Route, baseline: Route) -> float:
    """Reduction of F versus the baseline, in percent (the paper's Fig. 5c measure)."""
    return 100.0 * (1.0 - route.cost / baseline.cost) if baseline.cost else 0.0


class RouteSummary(TypedDict):
    sequence: list[str]
    cost: float
    distance_m: float


class Baseline(RouteSummary):
    gain_pct: float


PlanLeg = TypedDict("PlanLeg", {"from": str, "to": str, "distance_m": float,
                                "t_next_s": float, "t_q_s": float})


class PlanStop(TypedDict):
    id: str
    east_m: float
    north_m: float
    task_gb: float
    hover_s: float


class PlanJson(RouteSummary):
    """plan.json (docs/planner.md says what each field measures)."""

    mission: str
    method: str
    seed: int
    legs: list[PlanLeg]
    stops: list[PlanStop]
    hover_s: float
    planner_s: float
    baseline: dict[str, Baseline]
    flight_energy: NotRequired[dict[str, float | bool]]


class _EnergyPart(TypedDict, total=False):
    flight_energy: dict[str, float | bool]


def _summary(route: Route) -> RouteSummary:
    return {"sequence": list(route.sequence), "cost": route.cost, "distance_m": route.distance_m}


def plan_json(route: Route, greedy: Route, planner_s: float,
              energy: FlightEnergy | None = None) -> PlanJson:
    """The plan.json document: the issue's fields, plus stops with their hover times and the
    flight's energy beside the battery."""
    energy_part: _EnergyPart = {} if energy is None else {"flight_energy": energy.to_dict()}
    return {
        "mission": route.mission,
        "method": route.method,
        "seed": route.seed,
        **_summary(route),
        "legs": [
            {"from": leg.from_id, "to": leg.to_id, "distance_m": leg.distance_m,
             "t_next_s": leg.t_next_s, "t_q_s": leg.t_q_s}
            for leg in route.legs
        ],
        "stops": [
            {"id": s.id, "east_m": s.east_m, "north_m": s.north_m, "task_gb": s.task_gb,
             "hover_s": s.hover_s}
            for s in route.stops
        ],
        "hover_s": sum(s.hover_s for s in route.stops),
        "planner_s": planner_s,
        "baseline": {"greedy": {**_summary(greedy), "gain_pct": gain_pct(route, greedy)}},
        **energy_part,
    }


def file_items(plan: UploadPlan) -> list[MissionItem]:
    """The leader's items exactly as `swarmctl run` uploads them (DO_CHANGE_SPEED included,
    so the file flies at the mission's speed), less the home slot: the files carry home on
    their own (WPL line 0, the `.plan`'s planned home)."""
    return [replace(it, seq=it.seq - 1) for it in plan.items[1:]]


def write_plan_outputs(out: Path, mission: Mission, route: Route, greedy: Route,
                       planner_s: float, energy: FlightEnergy | None = None
                       ) -> tuple[Path, ...]:
    """Write the four files for the leader's route into `out` (created if missing): all
    four into a temporary directory beside them first, then each moved into place, so a
    failure leaves no half-written or stale-beside-new set."""
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out, prefix=".plan-") as tmp:
        staged = tuple(Path(tmp) / f for f in FILES)
        document = plan_json(route, greedy, planner_s, energy)
        staged[0].write_text(json.dumps(document, indent=2, allow_nan=False) + "\n")
        write_route_png(staged[1], route, greedy)
        items = file_items(upload_plan(build_missions(route, mission)[0], route, mission))
        o = mission.origin
        home = Home(o.lat, o.lon, o.alt_m)
        write_qgc_plan(staged[2], items, home, mission.speed_mps)
        write_wpl(staged[3], items, home)
        paths = tuple(out / f for f in FILES)
        for src, dst in zip(staged, paths, strict=True):
            os.replace(src, dst)
    return paths
