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
DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED

FLOWN_NAV_COMMANDS = frozenset(
    {NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF}
)
POSITIONED_COMMANDS = frozenset({NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF})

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
    (DO_*, CONDITION_*) are stored and skipped, except DO_CHANGE_SPEED, which is obeyed.
    Every parameter the vehicle reads must be finite and in range: a NaN or infinite hold or
    acceptance radius is the answer's INVALID_PARAM, not a vehicle that hangs at a waypoint.
    """
    is_nav = item.command < mavlink.MAV_CMD_NAV_LAST
    if is_nav and item.command not in FLOWN_NAV_COMMANDS:
        return mavlink.MAV_MISSION_UNSUPPORTED
    frames = POSITION_FRAMES if item.command in POSITIONED_COMMANDS else ANY_FRAMES
    if item.frame not in frames:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    if item.command in POSITIONED_COMMANDS:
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
    return mavlink.MAV_MISSION_ACCEPTED


def relative_alt(item: MissionItem, home_alt_amsl: float) -> float:
    """The item's altitude above home, m."""
    return item.z - home_alt_amsl if item.frame in ABSOLUTE_FRAMES else item.z
