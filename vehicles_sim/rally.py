"""Rally points as ArduCopter keeps them: the item check, and where RTL goes.

No I/O. A rally mission (MAV_MISSION_TYPE_RALLY) is NAV_RALLY_POINT items at an altitude
above home; RTL flies to the nearest one instead of home when it is closer than home and
within 300 m, ArduCopter's defaults RALLY_INCL_HOME = 1 and RALLY_LIMIT_KM = 0.3 (neither
is a parameter here).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicles_sim.kinematics import Vec3
from vehicles_sim.mission import RELATIVE_FRAMES, MissionItem

RALLY_POINT = mavlink.MAV_CMD_NAV_RALLY_POINT
RALLY_LIMIT_M = 300.0
"""A rally point farther than this from the vehicle is not used (RALLY_LIMIT_KM)."""


def check_rally_item(item: MissionItem) -> int:
    """The MAV_MISSION_RESULT for one uploaded rally item, in ArduPilot's order: the
    command, the frame (relative altitude only), latitude, longitude, then an altitude that
    fits its int16 metres (and is a number: ArduPilot would store a NaN's cast)."""
    if item.command != RALLY_POINT:
        return mavlink.MAV_MISSION_UNSUPPORTED
    if item.frame not in RELATIVE_FRAMES:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    if not abs(item.x) <= 90e7:
        return mavlink.MAV_MISSION_INVALID_PARAM5_X
    if not abs(item.y) <= 180e7:
        return mavlink.MAV_MISSION_INVALID_PARAM6_Y
    if not (math.isfinite(item.z) and -32768.0 <= item.z <= 32767.0):
        return mavlink.MAV_MISSION_INVALID_PARAM7
    return mavlink.MAV_MISSION_ACCEPTED


def return_target(here: Vec3, rally_points: Sequence[Vec3]) -> Vec3:
    """Where RTL returns from `here`: the nearest rally point (east, north, its altitude
    above home) if it is within RALLY_LIMIT_M and closer than home, else home at 0 m.
    Distances are horizontal, as ArduPilot measures them."""
    home: Vec3 = (0.0, 0.0, 0.0)
    if not rally_points:
        return home
    nearest = min(rally_points, key=lambda p: math.hypot(p[0] - here[0], p[1] - here[1]))
    distance = math.hypot(nearest[0] - here[0], nearest[1] - here[1])
    if distance > RALLY_LIMIT_M or distance >= math.hypot(here[0], here[1]):
        return home
    return nearest
