"""Propulsion energy (the paper's Eq. 17) and the battery it drains.

Power is `policies.system_model.propulsion_power` of the horizontal speed. Climbing and
descending are charged at that same power (hover power when the motion is purely vertical):
Eq. 17 is a level-flight model and the paper adds no climb term, so neither do we; the work
against gravity of a 10 m climb of a 2 kg copter (about 0.05 Wh) is small beside the hover
energy spent during it at 2.5 m/s (about 0.19 Wh). A landed or disarmed vehicle draws nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

from policies.system_model import RotorcraftParams, propulsion_power

CELLS = 4
FULL_CELL_V = 4.2
EMPTY_CELL_V = 3.5
"""A 4S lithium-polymer pack whose voltage falls linearly with charge (shown in SYS_STATUS)."""
MEAN_PACK_V = CELLS * (FULL_CELL_V + EMPTY_CELL_V) / 2
"""The pack's voltage averaged over a full discharge: what converts its mAh to Wh."""


def flight_power(horizontal_speed_mps: float, rotor: RotorcraftParams) -> float:
    """Power drawn in the air, W: Eq. 17 of the horizontal speed (hover power at 0)."""
    return propulsion_power(horizontal_speed_mps, rotor)


@dataclass
class Battery:
    """Energy left in the pack; `used_j` is the integral of flight power over simulated time."""

    capacity_wh: float
    used_j: float = 0.0

    def drain(self, power_w: float, dt_s: float) -> None:
        self.used_j += power_w * dt_s

    @property
    def capacity_j(self) -> float:
        return self.capacity_wh * 3600.0

    @property
    def remaining_fraction(self) -> float:
        return max(0.0, 1.0 - self.used_j / self.capacity_j)

    @property
    def remaining_pct(self) -> float:
        return 100.0 * self.remaining_fraction

    @property
    def voltage(self) -> float:
        """Pack voltage, V: linear from 16.8 V full to 14.0 V empty."""
        return CELLS * (EMPTY_CELL_V + (FULL_CELL_V - EMPTY_CELL_V) * self.remaining_fraction)
