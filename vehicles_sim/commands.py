"""MAV_CMD commands that act on the flight (COMMAND_LONG and COMMAND_INT share them).

Commands about messages (intervals, REQUEST_MESSAGE) need the link and live in `endpoint`.
Every parameter a command reads is checked before the vehicle sees it: a NaN, an infinity
or a value out of range gets MAV_RESULT_DENIED (ARM_DISARM with param1 neither 0 nor 1:
MAV_RESULT_UNSUPPORTED, as ArduPilot answers), never an exception or a wrong reading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicles_sim.mission import ABSOLUTE_FRAMES, RELATIVE_FRAMES, yaw_error
from vehicles_sim.modes import CopterMode, parse_mode
from vehicles_sim.vehicle import MAX_ALT_M, VehicleModel

FORCE_MAGIC = 21196
"""param2 of MAV_CMD_COMPONENT_ARM_DISARM that forces a disarm in the air."""


def as_index(x: float, limit: int = 1 << 24) -> int | None:
    """`x` as an index in [0, limit) when it is a whole finite number, else None."""
    return int(x) if math.isfinite(x) and x == int(x) and 0 <= x < limit else None


def _position_ok(lat: float, lon: float, alt: float) -> bool:
    return (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(alt)
            and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and abs(alt) <= MAX_ALT_M)


@dataclass(frozen=True)
class CommandArgs:
    """The seven parameters; for COMMAND_INT, lat/lon come from x/y (degrees)."""

    params: tuple[float, float, float, float, float, float, float]
    lat: float
    lon: float
    frame: int | None = None
    """COMMAND_INT's frame; None for COMMAND_LONG."""

    @property
    def alt(self) -> float:
        return self.params[6]


def _set_home(v: VehicleModel, args: CommandArgs) -> bool:
    """DO_SET_HOME as ArduCopter reads it: param1 1 (or lat and lon 0) is here; 0 is the
    location, its altitude AMSL from COMMAND_LONG (ArduCopter takes it in MAV_FRAME_GLOBAL)
    or in COMMAND_INT's frame, GLOBAL or GLOBAL_RELATIVE_ALT (or their _INT forms)."""
    p = args.params
    if p[0] == 1.0 or (p[0] == 0.0 and args.lat == 0.0 and args.lon == 0.0):
        return v.set_home()
    if p[0] != 0.0 or not _position_ok(args.lat, args.lon, args.alt):
        return False
    if args.frame is None or args.frame in ABSOLUTE_FRAMES:
        return v.set_home((args.lat, args.lon, args.alt))
    if args.frame in RELATIVE_FRAMES:
        return v.set_home((args.lat, args.lon, v.frame.alt0 + args.alt))
    return False


def flight_command(v: VehicleModel, command: int, args: CommandArgs) -> int | None:
    """Run `command` on the vehicle; the MAV_RESULT, or None if it is not a flight command."""
    p = args.params
    denied = mavlink.MAV_RESULT_DENIED
    if command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
        if p[0] not in (0.0, 1.0):
            return mavlink.MAV_RESULT_UNSUPPORTED
        ok = v.arm() if p[0] == 1.0 else v.disarm(force=p[1] == FORCE_MAGIC)
    elif command == mavlink.MAV_CMD_NAV_TAKEOFF:
        if not (math.isfinite(args.alt) and args.alt <= MAX_ALT_M):
            return denied
        ok = v.takeoff(args.alt)
    elif command == mavlink.MAV_CMD_DO_SET_MODE:
        base, custom = as_index(p[0], 1 << 8), as_index(p[1], 1 << 32)
        if base is None or custom is None:
            return denied
        mode = parse_mode(custom)
        if not base & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or mode is None:
            return mavlink.MAV_RESULT_UNSUPPORTED
        ok = v.set_mode(mode)
    elif command == mavlink.MAV_CMD_MISSION_START:
        first = as_index(p[0], 1 << 16)
        ok = first is not None and v.start_mission(first)
    elif command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        ok = v.set_mode(CopterMode.RTL)
    elif command == mavlink.MAV_CMD_NAV_LAND:
        ok = v.set_mode(CopterMode.LAND)
    elif command == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
        seq = as_index(p[0], 1 << 16)
        ok = seq is not None and v.set_current(seq)
    elif command == mavlink.MAV_CMD_DO_CHANGE_SPEED:
        ok = math.isfinite(p[1]) and v.set_speed(p[1])
    elif command == mavlink.MAV_CMD_DO_SET_HOME:
        ok = _set_home(v, args)
    elif command == mavlink.MAV_CMD_CONDITION_YAW:
        yaw = p[:4]
        if not all(map(math.isfinite, yaw)) or yaw_error(*yaw) != mavlink.MAV_MISSION_ACCEPTED:
            return denied
        ok = v.condition_yaw(p[0], p[1], int(p[2]), p[3] == 1.0)
    elif command == mavlink.MAV_CMD_DO_REPOSITION:
        ok = _position_ok(args.lat, args.lon, args.alt) and v.reposition(args.lat, args.lon,
                                                                          args.alt)
    elif command == mavlink.MAV_CMD_DO_FENCE_ENABLE:
        action = as_index(p[0])
        if action is None:
            return denied
        if not v.fence_enable(action):  # ArduCopter: FAILED for no fence or another action
            return mavlink.MAV_RESULT_FAILED
        ok = True
    else:
        return None
    return mavlink.MAV_RESULT_ACCEPTED if ok else denied
