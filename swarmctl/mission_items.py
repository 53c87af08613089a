"""MAVLink mission items as named, defaulted data (what MISSION_ITEM_INT carries).

Positions are kept as MISSION_ITEM_INT keeps them: x = latitude and y = longitude in degE7
integers, z = altitude in metres relative to home (frame MAV_FRAME_GLOBAL_RELATIVE_ALT_INT).
Integers make round trips through files and the wire exact; `lat`/`lon` give degrees.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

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


@dataclass(frozen=True)
class MissionItem:
    """One mission item; field names and meanings as in MAVLink's MISSION_ITEM_INT."""

    seq: int
    command: int
    """MAV_CMD_*, e.g. MAV_CMD_NAV_WAYPOINT."""
    x: int = 0
    """Latitude, degE7."""
    y: int = 0
    """Longitude, degE7."""
    z: float = 0.0
    """Altitude in metres, relative to home in the default frame."""
    frame: int = MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    """NAV_WAYPOINT: hold time in seconds; NAV_TAKEOFF: pitch (ignored by multicopters)."""
    param2: float = 0.0
    """NAV_WAYPOINT: acceptance radius in metres (0: the autopilot's default)."""
    param3: float = 0.0
    param4: float = 0.0
    """NAV_WAYPOINT / NAV_TAKEOFF: yaw in degrees."""
    mission_type: int = MAV_MISSION_TYPE_MISSION

    @property
    def lat(self) -> float:
        return self.x / DEG_E7

    @property
    def lon(self) -> float:
        return self.y / DEG_E7

    @classmethod
    def at(cls, seq: int, command: int, lat: float, lon: float, alt_m: float,
           **fields: float | int) -> MissionItem:
        """An item at (lat, lon) in degrees, `alt_m` above home."""
        return cls(seq=seq, command=command, x=to_deg_e7(lat), y=to_deg_e7(lon), z=alt_m,
                   **fields)  # type: ignore[arg-type]
