"""The planned flight's energy beside the battery a vehicle carries, so that a mission no
vehicle could finish is flagged before anyone flies it.

The estimate charges what the simulated vehicles charge (`vehicles_sim.energy`): Eq. 17's
power at the mission's cruise speed over the route's length, hover power while hovering at
the stops and while climbing to and descending from the flight altitude at the vehicles'
default climb and descent rates. A follower flies the leader's route shifted by its slot,
so the same length to within its offsets. The battery and its failsafe reserve are the
vehicles' defaults unless a run sets the capacity (`--battery-wh`).
"""

from __future__ import annotations

from dataclasses import dataclass

from policies.system_model import propulsion_power
from swarmctl.mission.files import Mission
from swarmctl.mission.route import Route
from vehicles_sim.params import MAH_TO_WH, SPECS_BY_NAME, battery_pct

DEFAULT_BATTERY_WH = SPECS_BY_NAME["BATT_CAPACITY"].default * MAH_TO_WH
RESERVE_PCT = battery_pct(SPECS_BY_NAME["BATT_LOW_MAH"].default,
                          SPECS_BY_NAME["BATT_CAPACITY"].default)
CLIMB_MPS = SPECS_BY_NAME["WPNAV_SPEED_UP"].default_si
DESCENT_MPS = SPECS_BY_NAME["WPNAV_SPEED_DN"].default_si


@dataclass(frozen=True)
class FlightEnergy:
    energy_wh: float
    battery_wh: float
    reserve_pct: float

    @property
    def usable_wh(self) -> float:
        """What the battery gives before its failsafe sends the vehicle home."""
        return self.battery_wh * (1.0 - self.reserve_pct / 100.0)

    @property
    def feasible(self) -> bool:
        return self.energy_wh <= self.usable_wh

    def to_dict(self) -> dict[str, float | bool]:
        return {"energy_wh": self.energy_wh, "battery_wh": self.battery_wh,
                "reserve_pct": self.reserve_pct, "feasible": self.feasible}

    def warning(self) -> str | None:
        """One line for the terminal when the flight does not fit, else None."""
        if self.feasible:
            return None
        return (f"the planned flight needs about {self.energy_wh:,.0f} Wh; a "
                f"{self.battery_wh:g} Wh battery gives {self.usable_wh:,.0f} Wh before its "
                f"{self.reserve_pct:g} % failsafe sends the vehicle home, so no vehicle would "
                f"finish the route")


def flight_energy(route: Route, mission: Mission, battery_wh: float | None = None
                  ) -> FlightEnergy:
    speed, alt = mission.speed_mps, mission.altitude_m
    hover_w = propulsion_power(0.0)
    cruise_j = propulsion_power(speed) * route.distance_m / speed
    hover_s = sum(stop.hover_s for stop in route.stops) + alt / CLIMB_MPS + alt / DESCENT_MPS
    return FlightEnergy((cruise_j + hover_w * hover_s) / 3600.0,
                        DEFAULT_BATTERY_WH if battery_wh is None else battery_wh, RESERVE_PCT)
