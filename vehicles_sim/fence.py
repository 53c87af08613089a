"""The geofence as ArduCopter keeps it: fence items checked, turned into zones, points tested.

No I/O. The fence mission (MAV_MISSION_TYPE_FENCE) is validated item by item as
ArduPilot's MissionItemProtocol_Fence converts each one, then as a whole as its
AC_PolyFence_loader::validate_fence does (polygon vertices consecutive with one count, at
least 3, positive radii, one return point), so a ground station gets ArduPilot's answers.
Valid items become inclusion and exclusion zones in the vehicle's local ENU frame.

Zone semantics are ArduCopter's with FENCE_OPTIONS = 0 (its default): the vehicle must be
inside *every* inclusion zone, polygon or circle (the allowed area is their intersection;
FENCE_OPTIONS bit 1 would make it the union, not modelled here), and outside every exclusion
zone. `Fence` adds the two parameter fences, the FENCE_RADIUS circle around home and the
FENCE_ALT_MAX ceiling; the zones, circles included, count only under FENCE_TYPE's polygon
bit (4), as on ArduCopter.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicles_sim.geodesy import LocalFrame
from vehicles_sim.kinematics import Vec3
from vehicles_sim.mission import MissionItem
from vehicles_sim.params import FENCE_ALT_MAX_BIT, FENCE_CIRCLE_BIT, FENCE_POLYGON_BIT

POLYGON_INCLUSION = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
POLYGON_EXCLUSION = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
CIRCLE_INCLUSION = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
CIRCLE_EXCLUSION = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
RETURN_POINT = mavlink.MAV_CMD_NAV_FENCE_RETURN_POINT
DO_FENCE_ENABLE = mavlink.MAV_CMD_DO_FENCE_ENABLE

POLYGONS = frozenset({POLYGON_INCLUSION, POLYGON_EXCLUSION})
CIRCLES = frozenset({CIRCLE_INCLUSION, CIRCLE_EXCLUSION})
FENCE_FRAMES = frozenset({
    mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
})
"""The frames ArduPilot takes a fence item in (the altitude is not used)."""
FENCE_NAMES = ((FENCE_ALT_MAX_BIT, "Max Alt"), (FENCE_CIRCLE_BIT, "Circle"),
               (FENCE_POLYGON_BIT, "Polygon"))
"""FENCE_TYPE bits as ArduCopter names them in its texts ("Polygon fence breached")."""

Point = tuple[float, float]
"""East, north, metres from home."""


def check_fence_item(item: MissionItem) -> int:
    """The MAV_MISSION_RESULT for one uploaded fence item, checked as ArduPilot converts it
    (frame, then a finite param1, then the command); the whole fence is `fence_problem`'s."""
    if item.frame not in FENCE_FRAMES:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    if not math.isfinite(item.param1):
        return mavlink.MAV_MISSION_INVALID_PARAM1
    if item.command in POLYGONS:
        if not 0.0 <= item.param1 <= 255.0:  # ArduPilot keeps the vertex count in a uint8
            return mavlink.MAV_MISSION_INVALID_PARAM1
    elif item.command not in CIRCLES and item.command != RETURN_POINT:
        return mavlink.MAV_MISSION_UNSUPPORTED
    return mavlink.MAV_MISSION_ACCEPTED


def fence_problem(items: Sequence[MissionItem]) -> str | None:
    """Why ArduPilot would refuse these (item-checked) fence items as a whole, in its words;
    None for a valid fence. ArduPilot answers such an upload MAV_MISSION_ERROR at the end."""
    polygon_command, count, left = 0, 0, 0
    return_points = 0
    for item in items:
        if item.command in POLYGONS:
            vertices = int(item.param1)
            if vertices < 3:
                return f"Invalid vertex count ({vertices})"
            if left == 0:
                polygon_command, count, left = item.command, vertices, vertices
            elif item.command != polygon_command:
                return "Received incorrect vertex type"
            elif vertices != count:
                return f"Unexpected vertex count want={count} got={vertices}"
            left -= 1
        elif left:
            return "Received incorrect type"
        elif item.command in CIRCLES and not item.param1 > 0.0:
            return "Non-positive circle radius"
        elif item.command == RETURN_POINT:
            return_points += 1
            if return_points > 1:
                return "Multiple return points"
        if not (abs(item.x) <= 90e7 and abs(item.y) <= 180e7):
            return "Bad lat or lon"
    return "Incorrect item count" if left else None


@dataclass(frozen=True)
class Polygon:
    """A polygon zone: its vertices in order (not closed), inclusion or exclusion."""

    vertices: tuple[Point, ...]
    inclusion: bool

    def contains(self, p: Point) -> bool:
        """Even-odd rule: a ray east of `p` crosses the boundary an odd number of times."""
        inside = False
        x, y = p
        for (x1, y1), (x2, y2) in _edges(self.vertices):
            if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
                inside = not inside
        return inside

    def distance(self, p: Point) -> float:
        """Distance from `p` to the nearest edge, m."""
        return min(_segment_distance(p, a, b) for a, b in _edges(self.vertices))


@dataclass(frozen=True)
class Circle:
    """A circle zone: centre, radius (m), inclusion or exclusion."""

    center: Point
    radius: float
    inclusion: bool


@dataclass(frozen=True)
class Zones:
    """The zones of a fence mission (its return point is stored with the items, not here:
    ArduCopter's breach RTL does not use it, only Plane's does)."""

    polygons: tuple[Polygon, ...] = ()
    circles: tuple[Circle, ...] = ()

    @property
    def empty(self) -> bool:
        """No zone to enforce (a return point alone is none, as ArduPilot counts fences)."""
        return not self.polygons and not self.circles

    def outside_by(self, p: Point) -> float | None:
        """How far `p` is past the zones, m (the largest of its violations: outside an
        inclusion zone, or inside an exclusion zone), or None when it breaches none."""
        worst: float | None = None
        for polygon in self.polygons:
            if polygon.contains(p) != polygon.inclusion:
                worst = max(worst or 0.0, polygon.distance(p))
        for circle in self.circles:
            off = math.dist(p, circle.center) - circle.radius
            excess = off if circle.inclusion else -off
            if excess > 0.0:
                worst = max(worst or 0.0, excess)
        return worst

    def smallest_inclusion_circle(self) -> float | None:
        """The radius of the smallest inclusion circle (pre-arm's margin check), or None."""
        radii = [c.radius for c in self.circles if c.inclusion]
        return min(radii) if radii else None


def zones_from_items(items: Sequence[MissionItem], frame: LocalFrame) -> Zones:
    """The zones of a fence that passed `check_fence_item` and `fence_problem`."""
    polygons: list[Polygon] = []
    circles: list[Circle] = []
    seq = 0
    while seq < len(items):
        item = items[seq]
        if item.command in POLYGONS:
            vertices = int(item.param1)
            points = tuple(_east_north(frame, it) for it in items[seq:seq + vertices])
            polygons.append(Polygon(points, item.command == POLYGON_INCLUSION))
            seq += vertices
            continue
        if item.command in CIRCLES:
            circles.append(Circle(_east_north(frame, item), item.param1,
                                  item.command == CIRCLE_INCLUSION))
        seq += 1
    return Zones(tuple(polygons), tuple(circles))


@dataclass(frozen=True)
class Fence:
    """The fences in force: `kinds` is the FENCE_TYPE bits enabled and present, with the
    FENCE_RADIUS circle around home (at the origin) and the FENCE_ALT_MAX ceiling."""

    kinds: int
    radius: float
    alt_max: float
    zones: Zones

    def breaches(self, position: Vec3) -> dict[int, float]:
        """The fences `position` (ENU above home) breaches, each with how far past it is, m;
        on a limit counts as past it, as ArduCopter's checks count it."""
        east, north, up = position
        past: dict[int, float] = {}
        if self.kinds & FENCE_ALT_MAX_BIT and up >= self.alt_max:
            past[FENCE_ALT_MAX_BIT] = up - self.alt_max
        away = math.hypot(east, north)
        if self.kinds & FENCE_CIRCLE_BIT and away >= self.radius:
            past[FENCE_CIRCLE_BIT] = away - self.radius
        if self.kinds & FENCE_POLYGON_BIT:
            zone_excess = self.zones.outside_by((east, north))
            if zone_excess is not None:
                past[FENCE_POLYGON_BIT] = zone_excess
        return past


def fence_names(bits: int) -> str:
    """ArduCopter's phrase for FENCE_TYPE `bits`: "Polygon fence", "Max Alt and Circle
    fences", "Max Alt, Circle and Polygon fences"."""
    names = [name for bit, name in FENCE_NAMES if bits & bit]
    listed = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
    return f"{listed} fence{'s' if len(names) > 1 else ''}"


def _east_north(frame: LocalFrame, item: MissionItem) -> Point:
    east, north, _ = frame.to_enu(item.lat, item.lon, frame.alt0)
    return east, north


def _edges(vertices: tuple[Point, ...]) -> list[tuple[Point, Point]]:
    return list(zip(vertices, vertices[1:] + vertices[:1], strict=True))


def _segment_distance(p: Point, a: Point, b: Point) -> float:
    (px, py), (ax, ay), (bx, by) = p, a, b
    dx, dy = bx - ax, by - ay
    length2 = dx * dx + dy * dy
    t = 0.0 if length2 == 0 else max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / length2))
    return math.hypot(px - (ax + t * dx), py - (ay + t * dy))
