"""The odometer: sparse samples joined along the plan's legs (no sockets)."""

from __future__ import annotations

import math

import pytest

from swarmctl.flight.odometer import Odometer

CORNERS = [(400.0, 0.0), (400.0, 500.0), (-200.0, 300.0)]
LEGS = 400.0 + 500.0 + math.hypot(600.0, 200.0) + math.hypot(200.0, 300.0)


def _tour(step_m: float) -> list[tuple[float, float]]:
    """Samples every `step_m` along launch -> corners -> launch, no sample at a corner."""
    vertices = [(0.0, 0.0), *CORNERS, (0.0, 0.0)]
    out, carry = [], step_m / 2
    for (ax, ay), (bx, by) in zip(vertices, vertices[1:], strict=False):
        length = math.hypot(bx - ax, by - ay)
        s = carry
        while s < length:
            out.append((ax + (bx - ax) * s / length, ay + (by - ay) * s / length))
            s += step_m
        carry = s - length
    return [*out, (0.0, 0.0)]


@pytest.mark.parametrize("keep_every", [1, 2, 3])
def test_samples_that_miss_every_corner_still_measure_the_legs(keep_every: int) -> None:
    odo = Odometer((0.0, 0.0), CORNERS)
    for e, n in _tour(50.0)[::keep_every]:
        odo.add(e, n)
    odo.add(0.0, 0.0)
    assert odo.distance_m == pytest.approx(LEGS, abs=1e-6)
    straight = sum(math.dist(a, b) for a, b in zip(_tour(50.0), _tour(50.0)[1:], strict=False))
    assert straight < LEGS - 10.0  # joining the same samples straight cuts the corners


def test_off_plan_samples_are_joined_straight_and_move_no_leg() -> None:
    """A failsafe return from the middle of the first leg goes home across the field."""
    odo = Odometer((0.0, 0.0), CORNERS)
    for e, n in [(100.0, 0.0), (200.0, 0.0), (150.0, 100.0), (50.0, 100.0), (0.0, 0.0)]:
        odo.add(e, n)
    assert odo.distance_m == pytest.approx(200.0 + 2 * math.hypot(50.0, 100.0) + 100.0)


def test_a_sample_within_tolerance_of_its_leg_counts_on_it() -> None:
    """The vehicle turns 2 m short of a waypoint (WPNAV_RADIUS), a little off the ideal leg."""
    odo = Odometer((0.0, 0.0), CORNERS)
    for e, n in [(398.0, 0.0), (398.5, 100.0), (400.0, 500.0)]:
        odo.add(e, n)
    assert odo.distance_m == pytest.approx(398.0 + math.dist((398.0, 0.0), (400.0, 0.0))
                                           + math.dist((400.0, 0.0), (398.5, 100.0))
                                           + math.dist((398.5, 100.0), (400.0, 500.0)))
