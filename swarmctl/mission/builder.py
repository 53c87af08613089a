"""Route + Mission -> one MAVLink mission per vehicle (pure: no sockets).

The leader (sysid 1) flies NAV_TAKEOFF, one NAV_WAYPOINT per stop, NAV_RETURN_TO_LAUNCH.
A waypoint's hold time (param1) is the stop's hover time of Eq. 24 / C8, rounded up to whole
seconds: the data collected there is processed before the swarm arrives at the next target,
and whole seconds mean the same on PX4 (float) and ArduPilot (integer seconds).
Followers (sysid 2..N) fly the same items at a fixed formation offset; the formation is
aligned with east/north rather than turning with the heading, so a follower's path is the
leader's path shifted and never crosses it at a turn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from swarmctl.mission.files import Mission
from swarmctl.mission.geo import ground_to_geodetic
from swarmctl.mission.items import (
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MissionItem,
    item_at,
)
from swarmctl.mission.route import Route


@dataclass(frozen=True)
class VehicleMission:
    sysid: int
    offset_east_m: float
    offset_north_m: float
    items: tuple[MissionItem, ...]


def hold_time_s(hover_s: float) -> float:
    """Whole seconds to hold at a stop so its processing ends before the next arrival."""
    return float(math.ceil(hover_s - 1e-6)) if hover_s > 0 else 0.0


def formation_offsets(formation: str, vehicles: int, spacing_m: float) -> list[tuple[float, float]]:
    """(east_m, north_m) of each vehicle relative to the leader, the leader first at (0, 0).

    line: abreast, alternately right and left (+s, -s, +2s, ...);
    v:    a chevron behind the leader, follower i at (+-r*s, -r*s) with r = ceil(i/2);
    grid: rows of ceil(sqrt(N)) vehicles going east, rows stacked southward, leader at a corner.
    """
    out = [(0.0, 0.0)]
    if formation == "grid":
        cols = math.ceil(math.sqrt(vehicles))
        out += [((i % cols) * spacing_m, -(i // cols) * spacing_m) for i in range(1, vehicles)]
        return out
    for i in range(1, vehicles):
        rank = math.ceil(i / 2)
        side = 1.0 if i % 2 else -1.0
        if formation == "line":
            out.append((side * rank * spacing_m, 0.0))
        elif formation == "v":
            out.append((side * rank * spacing_m, -rank * spacing_m))
        else:
            raise ValueError(f"unknown formation {formation!r}")
    return out


def vehicle_items(route: Route, mission: Mission, east_m: float = 0.0,
                  north_m: float = 0.0) -> tuple[MissionItem, ...]:
    """Takeoff at the vehicle's own slot above home, the route shifted by its offset, RTL."""
    o = mission.origin
    alt = mission.altitude_m

    def geo(e: float, n: float) -> tuple[float, float]:
        return ground_to_geodetic(e, n, o.lat, o.lon, o.alt_m)

    items = [item_at(0, MAV_CMD_NAV_TAKEOFF, *geo(east_m, north_m), alt)]
    for stop in route.stops:
        lat, lon = geo(stop.east_m + east_m, stop.north_m + north_m)
        items.append(item_at(len(items), MAV_CMD_NAV_WAYPOINT, lat, lon, alt,
                                    param1=hold_time_s(stop.hover_s)))
    items.append(MissionItem(seq=len(items), frame=MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                             command=MAV_CMD_NAV_RETURN_TO_LAUNCH))
    return tuple(items)


def build_missions(route: Route, mission: Mission) -> list[VehicleMission]:
    """One mission per vehicle, sysid 1 (the leader) first."""
    sw = mission.swarm
    return [
        VehicleMission(sysid, e, n, vehicle_items(route, mission, e, n))
        for sysid, (e, n) in enumerate(
            formation_offsets(sw.formation, sw.vehicles, sw.spacing_m), start=1)
    ]
