"""MAV_CMD commands that act on the flight (COMMAND_LONG and COMMAND_INT share them).

Commands about messages (intervals, REQUEST_MESSAGE) need the link and live in `endpoint`.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicles_sim.modes import CopterMode, parse_mode
from vehicles_sim.vehicle import VehicleModel

FORCE_MAGIC = 21196
"""param2 of MAV_CMD_COMPONENT_ARM_DISARM that forces a disarm in the air."""


@dataclass(frozen=True)
class CommandArgs:
    """The seven parameters; for COMMAND_INT, lat/lon come from x/y (degrees)."""

    params: tuple[float, float, float, float, float, float, float]
    lat: float
    lon: float

    @property
    def alt(self) -> float:
        return self.params[6]


def flight_command(v: VehicleModel, command: int, args: CommandArgs) -> int | None:
    """Run `command` on the vehicle; the MAV_RESULT, or None if it is not a flight command."""
    p = args.params
    if command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
        ok = v.arm() if p[0] == 1 else v.disarm(force=int(p[1]) == FORCE_MAGIC)
    elif command == mavlink.MAV_CMD_NAV_TAKEOFF:
        ok = v.takeoff(args.alt)
    elif command == mavlink.MAV_CMD_DO_SET_MODE:
        mode = parse_mode(int(p[1]))
        if not int(p[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or mode is None:
            return mavlink.MAV_RESULT_UNSUPPORTED
        ok = v.set_mode(mode)
    elif command == mavlink.MAV_CMD_MISSION_START:
        ok = v.start_mission(int(p[0]))
    elif command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        ok = v.set_mode(CopterMode.RTL)
    elif command == mavlink.MAV_CMD_NAV_LAND:
        ok = v.set_mode(CopterMode.LAND)
    elif command == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
        ok = v.set_current(int(p[0]))
    elif command == mavlink.MAV_CMD_DO_CHANGE_SPEED:
        ok = v.set_speed(p[1])
    elif command == mavlink.MAV_CMD_DO_REPOSITION:
        ok = v.reposition(args.lat, args.lon, args.alt)
    else:
        return None
    return mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_DENIED
