"""The vehicle's yaw: the course it flies, and CONDITION_YAW's turn as ArduCopter sets it up
(AutoYaw::set_fixed_yaw). A turn is a constant rate and nothing else: no yaw acceleration,
no overshoot. Pure functions; `vehicle` keeps the state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

MAX_YAW_RATE_DPS = 60.0
"""ArduCopter's ATC_SLEW_YAW default (6000 cdeg/s): a turn is no faster, and this fast when
CONDITION_YAW gives no rate."""


@dataclass
class Turn:
    """A turn under way: `left_deg` still to turn (+ clockwise) at `rate_dps`, ending on
    `target_deg`."""

    left_deg: float
    rate_dps: float
    target_deg: float


def course_deg(east: float, north: float) -> float:
    """The direction of a horizontal velocity, degrees clockwise from north, 0..360."""
    return math.degrees(math.atan2(east, north)) % 360.0


def start_turn(heading: float, angle: float, rate: float, direction: int,
               relative: bool) -> Turn | None:
    """The turn CONDITION_YAW asks for from `heading` (None: nothing to turn). A relative
    angle turns that far, clockwise unless direction is -1; an absolute one the short way
    (180 deg: clockwise), or the way direction says; at `rate`, at most (and when 0)
    MAX_YAW_RATE_DPS."""
    if relative:
        offset = angle * (direction or 1)
    else:
        offset = 180.0 - (180.0 - (angle - heading)) % 360.0  # in (-180, 180]
        if direction < 0 < offset:
            offset -= 360.0
        elif offset < 0 < direction:
            offset += 360.0
    speed = min(rate, MAX_YAW_RATE_DPS) if rate > 0 else MAX_YAW_RATE_DPS
    return Turn(offset, speed, (heading + offset) % 360.0) if offset else None


def turn_for(turn: Turn, heading: float, seconds: float) -> float:
    """The heading after `seconds` more of `turn` (which keeps what is left)."""
    step = math.copysign(min(abs(turn.left_deg), turn.rate_dps * seconds), turn.left_deg)
    turn.left_deg -= step
    if abs(turn.left_deg) <= 1e-9:
        turn.left_deg = 0.0
        return turn.target_deg
    return (heading + step) % 360.0
