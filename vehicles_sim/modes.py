"""ArduPilot Copter flight modes (HEARTBEAT custom_mode), the flavour every vehicle speaks.

ArduPilot's numbering is what MAVProxy (`mode auto`) and MAVSDK map to flight modes when the
heartbeat says MAV_AUTOPILOT_ARDUPILOTMEGA and MAV_TYPE_QUADROTOR.
"""

from __future__ import annotations

from enum import IntEnum


class CopterMode(IntEnum):
    """The ArduPilot Copter modes the simulator flies; other numbers are refused."""

    STABILIZE = 0
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    LAND = 9
    BRAKE = 17


def parse_mode(value: int) -> CopterMode | None:
    """The mode for a custom_mode number, or None when the simulator does not fly it."""
    try:
        return CopterMode(int(value))
    except ValueError:
        return None
