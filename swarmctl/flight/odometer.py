"""Horizontal distance flown, from sparse position samples and the uploaded plan (pure).

At speed-up 100 a vehicle's 20 Hz position stream is one sample per 5 s of simulated time,
about 50 m apart at cruise, so joining samples with straight lines cuts every corner. The
plan says where the corners are: the vehicle flies straight legs launch -> waypoint ->
... -> launch. Each sample is matched to the leg it lies on; when two consecutive samples
lie on different legs, the distance between them goes through the corners in between.

This needs no MISSION_ITEM_REACHED. Adding a corner when that message arrived was exact
while the message came in order with the positions, but under packet loss a corner
recovered later from MISSION_CURRENT landed behind positions already on the next leg, and
the detour back to it inflated the distance (docs/controller.md).

A sample further than `tolerance_m` from the legs it could be on (a failsafe's direct
return, a manual flight) is off the plan: it is joined by a straight line and moves no leg.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

Point = tuple[float, float]

LEG_TOLERANCE_M = 5.0
"""How far off its leg a sample on it may lie: the vehicle turns for the next waypoint once
within the acceptance radius (WP_RADIUS, 2 m by default), so it cuts each corner by that."""
LOOKAHEAD_LEGS = 2
"""Legs past the current one a sample may jump to. Further would mean every sample of two
whole legs lost in a row; nearer keeps an off-plan return home from claiming a later leg it
happens to cross."""


def _segment_distance(p: Point, a: Point, b: Point) -> float:
    ax, ay = b[0] - a[0], b[1] - a[1]
    length2 = ax * ax + ay * ay
    t = 0.0 if length2 == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * ax + (p[1] - a[1]) * ay)
                                              / length2))
    return math.hypot(p[0] - a[0] - t * ax, p[1] - a[1] - t * ay)


@dataclass
class Odometer:
    """Sums the horizontal track of one vehicle from `launch` through `corners` in order.

    The legs are launch -> corners[0] -> ... -> corners[-1] -> launch (the return)."""

    launch: Point
    corners: Sequence[Point]
    tolerance_m: float = LEG_TOLERANCE_M
    distance_m: float = 0.0
    _vertices: list[Point] = field(init=False, repr=False)
    _leg: int = field(init=False, default=0)
    _last: Point = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._vertices = [self.launch, *self.corners, self.launch]
        self._last = self.launch

    def add(self, east_m: float, north_m: float) -> float:
        """Take the next sample (in time order); return the distance so far."""
        p = (east_m, north_m)
        leg = self._leg_of(p)
        if leg is None or leg == self._leg:
            step = math.dist(self._last, p)
        else:
            v = self._vertices
            step = (math.dist(self._last, v[self._leg + 1])
                    + sum(math.dist(v[k], v[k + 1]) for k in range(self._leg + 1, leg))
                    + math.dist(v[leg], p))
            self._leg = leg
        self.distance_m += step
        self._last = p
        return self.distance_m

    def _leg_of(self, p: Point) -> int | None:
        """The first leg from the current one on that `p` lies on, or None (off the plan)."""
        v = self._vertices
        last = min(self._leg + LOOKAHEAD_LEGS, len(v) - 2)
        for leg in range(self._leg, last + 1):
            if _segment_distance(p, v[leg], v[leg + 1]) <= self.tolerance_m:
                return leg
        return None
