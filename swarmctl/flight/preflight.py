"""Preflight: what must hold for every vehicle before any of them arms, as one pure check.

A swarm mission is flown by all its vehicles or by none: a follower missing from the
formation, a leader that will fail safe seconds after take-off, or a vehicle parked where it
last landed would each fly a mission other than the one planned, and report it as flown.
The controller gathers what the ground heard (`VehicleState`) and the vehicles' own battery
parameters, and this module says, per vehicle, what is wrong, in words a user can act on.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Set
from dataclasses import dataclass

from swarmctl.flight.state import GROUND_M, VehicleState
from vehicles_sim.params import MAH_TO_WH, battery_pct

HOME_TOLERANCE_M = 25.0
"""How far (horizontally) a vehicle may stand from its parking spot at the mission's home.
A vehicle that landed at a target is hundreds of metres off; GPS noise is metres."""

MIN_FIX_TYPE = 3
"""GPS_RAW_INT.fix_type a vehicle needs to fly a mission: a 3D fix, as ArduCopter's
pre-arm check asks."""


@dataclass(frozen=True)
class Battery:
    """A vehicle's own battery, as its parameters say."""

    capacity_wh: float
    failsafe_pct: float

    @classmethod
    def from_params(cls, values: Mapping[str, float]) -> Battery:
        """From the vehicle's BATT_CAPACITY and BATT_LOW_MAH (mAh, ArduCopter's units)."""
        capacity = values["BATT_CAPACITY"]
        return cls(capacity * MAH_TO_WH, battery_pct(values["BATT_LOW_MAH"], capacity))


@dataclass(frozen=True)
class Expected:
    """What the mission expects of every vehicle."""

    homes: Mapping[int, tuple[float, float]]
    """sysid -> its parking spot, east/north metres of the mission's home."""
    energy_wh: float
    """The planned flight's energy (`mission.flight_energy`), the same for every vehicle."""


def problems(expected: Expected, states: Mapping[int, VehicleState], answered: set[int],
             batteries: Mapping[int, Battery | None], strangers: Set[int] = frozenset()
             ) -> dict[int, list[str]]:
    """sysid -> why it may not fly (empty when none is wrong). `answered`: the sysids found
    as autopilots; `strangers`: autopilots heard that the mission does not fly."""
    out: dict[int, list[str]] = {}
    for sysid, home in expected.homes.items():
        if sysid not in answered:
            out[sysid] = ["no autopilot heartbeat"]
            continue
        why = _vehicle(states[sysid], home, expected.energy_wh, batteries.get(sysid))
        if why:
            out[sysid] = why
    for sysid in sorted(strangers):
        out[sysid] = [f"answers, but the mission flies {len(expected.homes)} vehicles "
                      f"(sysids 1-{len(expected.homes)})"]
    return out


def _vehicle(state: VehicleState, home: tuple[float, float], energy_wh: float,
             battery: Battery | None) -> list[str]:
    why: list[str] = []
    if state.armed:
        why.append("already armed")
    if state.failsafe is not None:
        why.append(f"in failsafe ({state.failsafe})")
    if state.gps_fix is None:
        why.append("no GPS_RAW_INT heard")
    elif state.gps_fix < MIN_FIX_TYPE:
        why.append(f"GPS fix type {state.gps_fix}, needs a 3D fix ({MIN_FIX_TYPE})")
    where = state.position
    if where is None:
        why.append("no position heard")
    else:
        off = math.hypot(where.east_m - home[0], where.north_m - home[1])
        if off > HOME_TOLERANCE_M:
            why.append(f"{off:,.0f} m from its home spot ({home[0]:g} m east, {home[1]:g} m "
                       f"north of the mission's home; at most {HOME_TOLERANCE_M:g} m)")
        if where.up_m > GROUND_M:
            why.append(f"not on the ground ({where.up_m:.1f} m up)")
    why += _battery(state.battery_pct, energy_wh, battery)
    return why


def _battery(pct: float | None, energy_wh: float, battery: Battery | None) -> list[str]:
    """The charge must cover the planned flight and still be above the failsafe level."""
    if pct is None:
        return ["no battery level heard"]
    if battery is None:
        return ["battery parameters (BATT_CAPACITY, BATT_LOW_MAH) not read"]
    need_pct = 100.0 * energy_wh / battery.capacity_wh
    if pct <= battery.failsafe_pct:
        return [f"battery {pct:g} % at or below its {battery.failsafe_pct:g} % failsafe"]
    if pct - need_pct < battery.failsafe_pct:
        return [f"battery {pct:g} %: the flight needs about {need_pct:,.0f} % of its "
                f"{battery.capacity_wh:g} Wh ({energy_wh:,.1f} Wh) and would end below its "
                f"{battery.failsafe_pct:g} % failsafe"]
    return []
