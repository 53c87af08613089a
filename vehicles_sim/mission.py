"""Mission items as plain data and the check that decides whether the vehicle can fly one.

The vehicle keeps items exactly as uploaded (so a download returns them bit for bit) and, as
ArduPilot does, treats item 0 as the home slot: flying starts at item 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT
NAV_LOITER_TIME = mavlink.MAV_CMD_NAV_LOITER_TIME
NAV_RETURN_TO_LAUNCH = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
NAV_LAND = mavlink.MAV_CMD_NAV_LAND
NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
NAV_LOITER_UNLIM = mavlink.MAV_CMD_NAV_LOITER_UNLIM
NAV_DELAY = mavlink.MAV_CMD_NAV_DELAY
DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED
DO_SET_HOME = mavlink.MAV_CMD_DO_SET_HOME
CONDITION_YAW = mavlink.MAV_CMD_CONDITION_YAW

FLOWN_NAV_COMMANDS = frozenset(
    {NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LOITER_UNLIM, NAV_DELAY, NAV_RETURN_TO_LAUNCH, NAV_LAND,
     NAV_TAKEOFF}
)
POSITIONED_COMMANDS = frozenset(
    {NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LOITER_UNLIM, NAV_LAND, NAV_TAKEOFF}
)
LOITERS = frozenset({NAV_LOITER_TIME, NAV_LOITER_UNLIM})
FINITE_PARAMS = frozenset({NAV_LOITER_TIME, NAV_LOITER_UNLIM, NAV_DELAY, DO_SET_HOME,
                           CONDITION_YAW})
"""Commands whose params 1-4 must all be finite, as ArduPilot's sanity check has it for every
command but the few whose yaw (param4) may be NaN."""
_INVALID_PARAM = (mavlink.MAV_MISSION_INVALID_PARAM1, mavlink.MAV_MISSION_INVALID_PARAM2,
                  mavlink.MAV_MISSION_INVALID_PARAM3, mavlink.MAV_MISSION_INVALID_PARAM4)

RELATIVE_FRAMES = frozenset(
    {mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
)
ABSOLUTE_FRAMES = frozenset({mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT})
POSITION_FRAMES = RELATIVE_FRAMES | ABSOLUTE_FRAMES
ANY_FRAMES = POSITION_FRAMES | {mavlink.MAV_FRAME_MISSION}

DEFAULT_CAPACITY = 1000
"""Items a vehicle stores; a longer upload is refused with MAV_MISSION_NO_SPACE."""
MAX_HOLD_S = 65_535.0
"""Longest hold (param1) an item may ask for: ArduPilot keeps it in a uint16 of seconds."""
MAX_ACCEPT_RADIUS_M = 10_000.0
"""Largest waypoint acceptance radius (param2); 0 means the vehicle's own WPNAV_RADIUS."""
MAX_ITEM_ALT_M = 20_000.0
"""Largest |z| of a positioned item, m (AMSL in the absolute frames)."""


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT, field for field: the one mission-item type of the project (the
    controller builds, uploads and compares these; the vehicle stores and flies them).

    x, y are latitude and longitude in degE7 integers, so round trips through files and the
    wire are exact; z is metres (above home in the relative frames).
    """

    seq: int
    frame: int
    """MAV_FRAME_*, e.g. MAV_FRAME_GLOBAL_RELATIVE_ALT_INT."""
    command: int
    """MAV_CMD_*, e.g. MAV_CMD_NAV_WAYPOINT."""
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    """NAV_WAYPOINT: hold time in seconds; NAV_TAKEOFF: pitch (ignored by multicopters)."""
    param2: float = 0.0
    """NAV_WAYPOINT: acceptance radius in metres (0: the autopilot's default)."""
    param3: float = 0.0
    param4: float = 0.0
    """NAV_WAYPOINT / NAV_TAKEOFF: yaw in degrees."""
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION

    @property
    def lat(self) -> float:
        return self.x / 1e7

    @property
    def lon(self) -> float:
        return self.y / 1e7

    @property
    def has_position(self) -> bool:
        """NAV_LAND and NAV_TAKEOFF may leave lat/lon 0: "here"."""
        return self.command in POSITIONED_COMMANDS and (self.x != 0 or self.y != 0)


def check_item(item: MissionItem) -> int:
    """The MAV_MISSION_RESULT the vehicle answers for `item` (MAV_MISSION_ACCEPTED if it flies).

    Unknown NAV commands are refused (the vehicle could not fly past them); other commands
    (DO_*, CONDITION_*) are stored and skipped, except DO_CHANGE_SPEED, DO_SET_HOME and
    CONDITION_YAW, which are obeyed. Every parameter the vehicle reads must be finite and in
    range: a NaN or infinite hold or acceptance radius is the answer's INVALID_PARAM, not a
    vehicle that hangs at a waypoint.
    """
    is_nav = item.command < mavlink.MAV_CMD_NAV_LAST
    if is_nav and item.command not in FLOWN_NAV_COMMANDS:
        return mavlink.MAV_MISSION_UNSUPPORTED
    params = (item.param1, item.param2, item.param3, item.param4)
    if item.command in FINITE_PARAMS:
        for code, value in zip(_INVALID_PARAM, params, strict=True):
            if not math.isfinite(value):
                return code
    if item.command == DO_SET_HOME and item.param1 not in (0.0, 1.0):
        return mavlink.MAV_MISSION_INVALID_PARAM1
    positioned = item.command in POSITIONED_COMMANDS or (
        item.command == DO_SET_HOME and item.param1 == 0.0)
    if item.frame not in (POSITION_FRAMES if positioned else ANY_FRAMES):
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    if positioned:
        if not -90e7 <= item.x <= 90e7:
            return mavlink.MAV_MISSION_INVALID_PARAM5_X
        if not -180e7 <= item.y <= 180e7:
            return mavlink.MAV_MISSION_INVALID_PARAM6_Y
        if not (math.isfinite(item.z) and abs(item.z) <= MAX_ITEM_ALT_M):
            return mavlink.MAV_MISSION_INVALID_PARAM7
    if item.command in (NAV_WAYPOINT, NAV_LOITER_TIME) and not 0.0 <= item.param1 <= MAX_HOLD_S:
        return mavlink.MAV_MISSION_INVALID_PARAM1
    if item.command == NAV_WAYPOINT and not 0.0 <= item.param2 <= MAX_ACCEPT_RADIUS_M:
        return mavlink.MAV_MISSION_INVALID_PARAM2
    if item.command == NAV_DELAY:
        return delay_error(*params)
    if item.command == CONDITION_YAW:
        return yaw_error(*params)
    return mavlink.MAV_MISSION_ACCEPTED


def delay_error(seconds: float, hour: float, minute: float, second: float) -> int:
    """NAV_DELAY's parameters checked (finite already): a delay of 0 < param1 <= MAX_HOLD_S,
    or (param1 0 or -1, read alike by ArduCopter) a UTC time of day in params 2-4, each
    whole and in range or -1 (not given)."""
    if seconds > 0.0:
        return (mavlink.MAV_MISSION_ACCEPTED if seconds <= MAX_HOLD_S
                else mavlink.MAV_MISSION_INVALID_PARAM1)
    if seconds not in (0.0, -1.0):
        return mavlink.MAV_MISSION_INVALID_PARAM1
    for code, value, top in zip(_INVALID_PARAM[1:], (hour, minute, second), (23, 59, 59),
                                strict=True):
        if value != -1.0 and not (value == int(value) and 0 <= value <= top):
            return code
    return mavlink.MAV_MISSION_ACCEPTED


def yaw_error(angle: float, rate: float, direction: float, relative: float) -> int:
    """CONDITION_YAW's parameters checked (finite already), as ArduCopter's command handler
    checks them and as MAVLink defines them: angle 0..360 deg, rate >= 0 deg/s (0: the
    default), direction -1 (counter-clockwise), 0 (shortest, or clockwise when relative)
    or 1, and 0 (absolute) or 1 (relative)."""
    if not 0.0 <= angle <= 360.0:
        return mavlink.MAV_MISSION_INVALID_PARAM1
    if rate < 0.0:
        return mavlink.MAV_MISSION_INVALID_PARAM2
    if direction not in (-1.0, 0.0, 1.0):
        return mavlink.MAV_MISSION_INVALID_PARAM3
    if relative not in (0.0, 1.0):
        return mavlink.MAV_MISSION_INVALID_PARAM4
    return mavlink.MAV_MISSION_ACCEPTED


def relative_alt(item: MissionItem, home_alt_amsl: float) -> float:
    """The item's altitude above home, m."""
    return item.z - home_alt_amsl if item.frame in ABSOLUTE_FRAMES else item.z
