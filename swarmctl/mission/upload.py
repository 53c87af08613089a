"""The missions as they go up the wire: the builder's items in ArduPilot's layout (pure).

`builder` says what each vehicle flies; this module adds what an ArduPilot-flavour
autopilot (ours, and the real one) needs around it, and remembers which uploaded item is
which target, so MISSION_ITEM_REACHED can be read back as "target q reached":

- seq 0 is the home slot (ArduPilot overwrites it with home and starts flying at seq 1; a
  QGC WPL file has the same line 0), so the builder's item i goes up as seq i + 1;
- right after the takeoff, a DO_CHANGE_SPEED to the mission's nu: the planner's leg times
  (Eq. 8, D / nu) hold only if the vehicle cruises at nu, and a mission item sets the speed
  on any autopilot, where a speed parameter differs by firmware (WPNAV_SPEED, MPC_XY_CRUISE).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, replace

from swarmctl.mission.builder import VehicleMission
from swarmctl.mission.files import Mission
from swarmctl.mission.items import (
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MissionItem,
    to_deg_e7,
)
from swarmctl.mission.route import Route

MAV_CMD_DO_CHANGE_SPEED = 178
MAV_FRAME_MISSION = 2
SPEED_TYPE_GROUND = 1.0
FLOWN = frozenset({MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_RETURN_TO_LAUNCH})


@dataclass(frozen=True)
class UploadPlan:
    """One vehicle's mission as uploaded, and the uploaded seq of every route stop."""

    sysid: int
    items: tuple[MissionItem, ...]
    target_seqs: tuple[tuple[int, str], ...]
    """(uploaded seq, target id) in visiting order."""
    offset_east_m: float
    offset_north_m: float
    waypoints: tuple[tuple[int, float, float], ...] = ()
    """(uploaded seq, east_m, north_m) of each target waypoint, formation offset included."""

    @property
    def last_seq(self) -> int:
        return len(self.items) - 1

    def target_at(self, seq: int) -> str | None:
        return dict(self.target_seqs).get(seq)

    @property
    def flown_seqs(self) -> tuple[int, ...]:
        """Items the vehicle reports reaching: takeoff, each waypoint, the return (no DO_*)."""
        return tuple(it.seq for it in self.items[1:] if it.command in FLOWN)


def home_item(mission: Mission) -> MissionItem:
    """Seq 0, marked current as ArduPilot and QGC do (MAVSDK refuses a mission without one)."""
    o = mission.origin
    return MissionItem(seq=0, command=MAV_CMD_NAV_WAYPOINT, frame=MAV_FRAME_GLOBAL, current=1,
                       x=to_deg_e7(o.lat), y=to_deg_e7(o.lon), z=o.alt_m)


def change_speed_item(seq: int, speed_mps: float) -> MissionItem:
    return MissionItem(seq=seq, command=MAV_CMD_DO_CHANGE_SPEED, frame=MAV_FRAME_MISSION,
                       param1=SPEED_TYPE_GROUND, param2=speed_mps, param3=-1.0)


def upload_plan(vm: VehicleMission, route: Route, mission: Mission) -> UploadPlan:
    """Home slot, the builder's items renumbered, DO_CHANGE_SPEED after the takeoff."""
    items = [home_item(mission)]
    targets: list[tuple[int, str]] = []
    waypoints: list[tuple[int, float, float]] = []
    stops = iter(route.stops)
    for it in vm.items:
        seq = len(items)
        items.append(replace(it, seq=seq))
        if it.command == MAV_CMD_NAV_WAYPOINT:
            stop = next(stops)
            targets.append((seq, stop.id))
            waypoints.append((seq, stop.east_m + vm.offset_east_m,
                              stop.north_m + vm.offset_north_m))
        if it.command == MAV_CMD_NAV_TAKEOFF:
            items.append(change_speed_item(len(items), mission.speed_mps))
    return UploadPlan(vm.sysid, tuple(items), tuple(targets), vm.offset_east_m,
                      vm.offset_north_m, tuple(waypoints))


def upload_plans(missions: list[VehicleMission], route: Route,
                 mission: Mission) -> list[UploadPlan]:
    return [upload_plan(vm, route, mission) for vm in missions]


def _f32(value: float) -> float:
    """A float as MISSION_ITEM_INT carries it (params and z are float32 on the wire)."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


def _same(a: float, b: float) -> bool:
    a, b = _f32(a), _f32(b)
    return a == b or (math.isnan(a) and math.isnan(b))


COMPARED = ("seq", "frame", "command", "autocontinue", "param1", "param2", "param3", "param4",
            "x", "y", "z", "mission_type")


def mission_difference(expected: tuple[MissionItem, ...] | list[MissionItem],
                       actual: list[MissionItem]) -> str | None:
    """Why a downloaded mission is not the uploaded one, or None when it is.

    Items from seq 1 on must match field by field (floats as float32). Seq 0 only has to be
    there: ArduPilot writes the vehicle's home into it, whatever was uploaded.
    """
    if len(actual) != len(expected):
        return f"read back {len(actual)} items, uploaded {len(expected)}"
    for want, got in zip(expected[1:], actual[1:], strict=True):
        for name in COMPARED:
            a, b = getattr(want, name), getattr(got, name)
            if not (_same(a, b) if isinstance(a, float) else a == b):
                return f"item {want.seq}: {name} is {b!r}, uploaded {a!r}"
    return None
