"""Straight-line multicopter motion with a horizontal speed and climb/descent limits.

Motion toward a target is piecewise constant in velocity, so `move_toward` is exact for any
time step: the simulator can take one step per telemetry tick at any speed-up and still stop
on the acceptance sphere, and the energy integral of Eq. 17 over the step is exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Limits:
    """Speed limits: horizontal nu, climb and descent rates, all m/s and positive."""

    speed: float
    climb: float
    descent: float


@dataclass(frozen=True)
class Step:
    """The outcome of moving for up to `dt`: where, how long it took, and at what velocity."""

    position: Vec3
    elapsed: float
    arrived: bool
    velocity: Vec3

    @property
    def horizontal_speed(self) -> float:
        return math.hypot(self.velocity[0], self.velocity[1])


def travel_time(delta: Vec3, limits: Limits) -> float:
    """Time to cover `delta` on a straight line, the slower of horizontal and vertical."""
    horizontal = math.hypot(delta[0], delta[1]) / limits.speed
    rate = limits.climb if delta[2] > 0 else limits.descent
    return max(horizontal, abs(delta[2]) / rate)


def move_toward(position: Vec3, target: Vec3, dt: float, limits: Limits,
                radius: float = 0.0) -> Step:
    """Move from `position` toward `target` for at most `dt` seconds, stopping `radius` short.

    `arrived` is true when the vehicle is within `radius` of the target at the end; `elapsed`
    is then the time it took to get there (<= dt), the rest of the step is the caller's.
    """
    delta = (target[0] - position[0], target[1] - position[1], target[2] - position[2])
    distance = math.sqrt(delta[0] ** 2 + delta[1] ** 2 + delta[2] ** 2)
    if distance <= radius:
        return Step(position, 0.0, True, (0.0, 0.0, 0.0))
    fraction = 1.0 - radius / distance
    needed = travel_time(delta, limits) * fraction
    velocity = (delta[0] * fraction / needed, delta[1] * fraction / needed,
                delta[2] * fraction / needed)
    if needed <= dt:
        end = (position[0] + delta[0] * fraction, position[1] + delta[1] * fraction,
               position[2] + delta[2] * fraction)
        return Step(end, needed, True, velocity)
    end = (position[0] + velocity[0] * dt, position[1] + velocity[1] * dt,
           position[2] + velocity[2] * dt)
    return Step(end, dt, False, velocity)
