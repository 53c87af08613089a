"""Building MAVLink mission items (`vehicles_sim.mission.MissionItem`, one MISSION_ITEM_INT).

Positions are kept as MISSION_ITEM_INT keeps them: x = latitude and y = longitude in degE7
integers, z = altitude in metres relative to home (frame MAV_FRAME_GLOBAL_RELATIVE_ALT_INT).
Integers make round trips through files and the wire exact; `lat`/`lon` give degrees.
"""

from __future__ import annotations

from typing import TypedDict, Unpack

from pymavlink.dialects.v20 import common as mavlink

from vehicles_sim.mission import MissionItem as MissionItem  # re-exported for the builder

MAV_CMD_NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT
MAV_CMD_NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
MAV_CMD_NAV_RETURN_TO_LAUNCH = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
MAV_FRAME_GLOBAL = mavlink.MAV_FRAME_GLOBAL
MAV_FRAME_GLOBAL_RELATIVE_ALT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
MAV_MISSION_TYPE_MISSION = mavlink.MAV_MISSION_TYPE_MISSION

DEG_E7 = 10_000_000


def to_deg_e7(deg: float) -> int:
    return round(deg * DEG_E7)


class ItemFields(TypedDict, total=False):
    """`MissionItem`'s fields besides the position, for `item_at`."""

    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    mission_type: int


def item_at(seq: int, command: int, lat: float, lon: float, alt_m: float,
            frame: int = MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            **fields: Unpack[ItemFields]) -> MissionItem:
    """An item at (lat, lon) in degrees, `alt_m` above home."""
    return MissionItem(seq=seq, frame=frame, command=command, x=to_deg_e7(lat),
                       y=to_deg_e7(lon), z=alt_m, **fields)
