"""Mission files for ground stations: QGroundControl `.plan` JSON and QGC WPL 110 text.

Both formats hold floating-point degrees in non-INT frames, so on the way out frame
GLOBAL_RELATIVE_ALT_INT (6) is written as GLOBAL_RELATIVE_ALT (3), and back again on the way
in; 7 decimals keep degE7 exact. A WPL file's line 0 is home (as QGroundControl, MAVProxy and
ArduPilot expect), so the mission's item i is the file's line i+1.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarmctl.errors import UserError
from swarmctl.mission.files import Mission
from swarmctl.mission.geo import geodetic_to_enu
from swarmctl.mission.items import (
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MissionItem,
    to_deg_e7,
)
from swarmctl.mission.route import Route

WPL_HEADER = "QGC WPL 110"
_TO_FILE_FRAME = {MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: MAV_FRAME_GLOBAL_RELATIVE_ALT}
_FROM_FILE_FRAME = {v: k for k, v in _TO_FILE_FRAME.items()}
QGC_FIRMWARE_ARDUPILOT = 3
QGC_VEHICLE_MULTIROTOR = 2
QGC_ALTITUDE_RELATIVE = 1
"""`globalPlanAltitudeMode`: altitudes relative to launch, as every item's frame says."""


@dataclass(frozen=True)
class Home:
    lat: float
    lon: float
    alt_m: float
    """Above mean sea level, as the vehicles report home."""


@dataclass(frozen=True)
class PlanFile:
    home: Home | None
    items: tuple[MissionItem, ...]


def _file_frame(item: MissionItem) -> int:
    return _TO_FILE_FRAME.get(item.frame, item.frame)


def _item_frame(frame: int) -> int:
    return _FROM_FILE_FRAME.get(frame, frame)


def _json_number(v: float) -> float | None:
    return None if math.isnan(v) else v


def to_qgc_plan(items: tuple[MissionItem, ...] | list[MissionItem], home: Home,
                cruise_speed_mps: float) -> dict[str, Any]:
    """The `.plan` document QGroundControl writes for a simple-item mission."""
    simple = [
        {
            "type": "SimpleItem",
            "autoContinue": bool(it.autocontinue),
            "command": it.command,
            "doJumpId": it.seq + 1,
            "frame": _file_frame(it),
            "params": [_json_number(p) for p in (it.param1, it.param2, it.param3, it.param4)]
            + [it.lat, it.lon, it.z],
        }
        for it in items
    ]
    return {
        "fileType": "Plan",
        "groundStation": "swarmctl",
        "version": 1,
        "mission": {
            "version": 2,
            "firmwareType": QGC_FIRMWARE_ARDUPILOT,
            "vehicleType": QGC_VEHICLE_MULTIROTOR,
            "globalPlanAltitudeMode": QGC_ALTITUDE_RELATIVE,
            "cruiseSpeed": cruise_speed_mps,
            "hoverSpeed": cruise_speed_mps,
            "plannedHomePosition": [home.lat, home.lon, home.alt_m],
            "items": simple,
        },
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
    }


def write_qgc_plan(path: Path, items: tuple[MissionItem, ...] | list[MissionItem], home: Home,
                   cruise_speed_mps: float) -> None:
    path.write_text(json.dumps(to_qgc_plan(items, home, cruise_speed_mps), indent=4) + "\n")


def read_qgc_plan(path: Path) -> PlanFile:
    """Read the simple items of a `.plan` file; anything else is a UserError naming the item."""
    name = str(path)
    try:
        doc = json.loads(Path(path).read_text())
        mission = doc["mission"]
        raw_items = mission["items"]
        lat, lon, alt = mission["plannedHomePosition"]
        home = Home(float(lat), float(lon), float(alt))
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
        raise UserError(f"{name}: not a QGroundControl plan ({exc})") from None
    items = []
    for i, raw in enumerate(raw_items):
        try:
            if raw.get("type") != "SimpleItem":
                raise ValueError(f"unsupported item type {raw.get('type')!r}")
            p = [math.nan if v is None else float(v) for v in raw["params"]]
            if len(p) != 7:
                raise ValueError("params must hold 7 numbers")
            items.append(MissionItem(
                seq=i, command=int(raw["command"]), frame=_item_frame(int(raw["frame"])),
                autocontinue=int(bool(raw.get("autoContinue", True))),
                param1=p[0], param2=p[1], param3=p[2], param4=p[3],
                x=to_deg_e7(p[4]), y=to_deg_e7(p[5]), z=p[6]))
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            raise UserError(f"{name}: mission item {i + 1}: {exc}") from None
    return PlanFile(home, tuple(items))


def _wpl_line(seq: int, current: int, frame: int, command: int, params: tuple[float, ...],
              lat: float, lon: float, alt: float, autocontinue: int) -> str:
    cols = [str(seq), str(current), str(frame), str(command)]
    cols += [f"{p:.8g}" for p in params]
    cols += [f"{lat:.7f}", f"{lon:.7f}", f"{alt:.6f}", str(autocontinue)]
    return "\t".join(cols)


def to_wpl(items: tuple[MissionItem, ...] | list[MissionItem], home: Home) -> str:
    lines = [WPL_HEADER, _wpl_line(0, 1, MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT,
                                   (0.0, 0.0, 0.0, 0.0), home.lat, home.lon, home.alt_m, 1)]
    lines += [
        _wpl_line(it.seq + 1, 0, _file_frame(it), it.command,
                  (it.param1, it.param2, it.param3, it.param4), it.lat, it.lon, it.z,
                  it.autocontinue)
        for it in items
    ]
    return "\n".join(lines) + "\n"


def write_wpl(path: Path, items: tuple[MissionItem, ...] | list[MissionItem], home: Home) -> None:
    path.write_text(to_wpl(items, home))


def read_wpl(path: Path) -> PlanFile:
    """Read a QGC WPL 110 file; line 0 in frame GLOBAL is taken as home."""
    name = str(path)
    try:
        lines = [ln.strip() for ln in Path(path).read_text().splitlines()]
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{name}: cannot read waypoint file ({exc})") from None
    if not lines or lines[0] != WPL_HEADER:
        raise UserError(f"{name}:1: not a '{WPL_HEADER}' waypoint file")
    home = None
    items: list[MissionItem] = []
    for n, line in enumerate(lines[1:], start=2):
        if not line or line.startswith("#"):
            continue
        cols = line.split()
        try:
            if len(cols) != 12:
                raise ValueError(f"expected 12 columns, got {len(cols)}")
            seq, current, frame, command = (int(c) for c in cols[:4])
            p1, p2, p3, p4, lat, lon, alt = (float(c) for c in cols[4:11])
            autocontinue = int(cols[11])
        except ValueError as exc:
            raise UserError(f"{name}:{n}: {exc}") from None
        if seq == 0 and frame == MAV_FRAME_GLOBAL and home is None and not items:
            home = Home(lat, lon, alt)
            continue
        items.append(MissionItem(seq=len(items), command=command, frame=_item_frame(frame),
                                 current=current, autocontinue=autocontinue, param1=p1,
                                 param2=p2, param3=p3, param4=p4, x=to_deg_e7(lat),
                                 y=to_deg_e7(lon), z=alt))
    return PlanFile(home, tuple(items))


def read_plan_file(path: Path) -> PlanFile:
    """A `.plan` (JSON) or WPL file, told apart by its first character."""
    try:
        head = Path(path).read_text().lstrip()[:1]
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read ({exc})") from None
    return read_qgc_plan(path) if head == "{" else read_wpl(path)


MATCH_M = 5.0
"""A waypoint within this distance of a mission target is taken to be that target."""


def import_route(path: Path, mission: Mission) -> Route:
    """The route a `.plan` (or WPL) file flies, as a `Route` over the mission's targets.

    Each NAV_WAYPOINT must lie within MATCH_M of a distinct target; legs, hover times and F
    are then computed with the mission's planner weights, so an edited route can be compared
    with a planned one.
    """
    from swarmctl.planner.routes import problem_of, to_route

    plan = read_plan_file(path)
    o = mission.origin
    problem = problem_of(mission)
    positions = problem.east_north_m
    order: list[int] = []
    for it in plan.items:
        if it.command != MAV_CMD_NAV_WAYPOINT:
            continue
        e, n, _ = geodetic_to_enu(it.lat, it.lon, o.alt_m, o.lat, o.lon, o.alt_m)
        gap = [math.hypot(e - x, n - y) for x, y in positions]
        q = min(range(len(gap)), key=gap.__getitem__)
        if gap[q] > MATCH_M:
            raise UserError(f"{path}: waypoint {it.seq + 1} is {gap[q]:.0f} m from the nearest "
                            f"target of '{mission.name}' ({problem.ids[q]})")
        if q + 1 in order:
            raise UserError(f"{path}: waypoint {it.seq + 1} visits {problem.ids[q]} again")
        order.append(q + 1)
    if not order:
        raise UserError(f"{path}: no waypoints")
    return to_route(problem, order, mission.name, "imported", mission.planner.seed)
