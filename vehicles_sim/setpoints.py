"""GUIDED setpoints (SET_POSITION_TARGET_GLOBAL_INT / _LOCAL_NED) read as ArduCopter reads them.

ArduCopter takes a setpoint only in GUIDED, looks at the type mask in groups (a group counts
as ignored only when all three of its bits are set), and then flies to the position when one
is given (a velocity beside it is feed-forward), else at the velocity, for at most
GUID_TIMEOUT (3 s) unless a new setpoint comes. Acceleration-only setpoints, body frames and
yaw are not modelled: they are ignored, as ArduCopter ignores a frame it does not know.
Everything here is pure; the vehicle model flies the result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicles_sim.geodesy import LocalFrame

POS_IGNORE = 0b000000111
VEL_IGNORE = 0b000111000

GLOBAL_FRAMES = {
    mavlink.MAV_FRAME_GLOBAL: "amsl", mavlink.MAV_FRAME_GLOBAL_INT: "amsl",
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT: "home",
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: "home",
    # No terrain model: the ground is flat at home's altitude, so terrain = home.
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT: "home", mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: "home",
}
LOCAL_FRAMES = (mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_OFFSET_NED)


@dataclass(frozen=True)
class Setpoint:
    """ENU metres above home (position) or m/s (velocity); exactly one is set."""

    position: tuple[float, float, float] | None = None
    velocity: tuple[float, float, float] | None = None


def _ignored(mask: int, group: int) -> bool:
    return mask & group == group


def _finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


def _choose(mask: int, position: tuple[float, float, float] | None,
            velocity: tuple[float, float, float]) -> Setpoint | None:
    if not _ignored(mask, POS_IGNORE):
        return Setpoint(position=position) if position is not None else None
    if not _ignored(mask, VEL_IGNORE) and _finite(*velocity):
        return Setpoint(velocity=velocity)
    return None


def from_global_int(msg: mavlink.MAVLink_message, frame: LocalFrame) -> Setpoint | None:
    """SET_POSITION_TARGET_GLOBAL_INT, or None when ArduCopter would ignore it."""
    datum = GLOBAL_FRAMES.get(msg.coordinate_frame)
    if datum is None:
        return None
    lat, lon = msg.lat_int / 1e7, msg.lon_int / 1e7
    position = None
    if _finite(msg.alt) and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0:
        east, north, _ = frame.to_enu(lat, lon, frame.alt0)
        position = (east, north, msg.alt - frame.alt0 if datum == "amsl" else msg.alt)
    return _choose(msg.type_mask, position, (msg.vy, msg.vx, -msg.vz))


def from_local_ned(msg: mavlink.MAVLink_message, here: tuple[float, float, float]
                   ) -> Setpoint | None:
    """SET_POSITION_TARGET_LOCAL_NED (LOCAL_NED from home, LOCAL_OFFSET_NED from `here`)."""
    if msg.coordinate_frame not in LOCAL_FRAMES:
        return None
    position = None
    if _finite(msg.x, msg.y, msg.z):
        position = (msg.y, msg.x, -msg.z)
        if msg.coordinate_frame == mavlink.MAV_FRAME_LOCAL_OFFSET_NED:
            position = (here[0] + position[0], here[1] + position[1], here[2] + position[2])
    return _choose(msg.type_mask, position, (msg.vy, msg.vx, -msg.vz))
