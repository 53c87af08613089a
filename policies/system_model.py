"""The paper's system model (Sections 3-4) as pure functions, one per equation.

Each function's docstring names its equation. Defaults come from Table II; choices the paper
leaves open are recorded in docs/system-model.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class RotorcraftParams:
    """Constants of the rotary-wing propulsion power model (Eq. 6).

    Values of Zeng, Xu and Zhang, "Energy Minimization for Wireless Communication with
    Rotary-Wing UAV", IEEE TWC 18(4), 2019, Table I: the model the paper adopts (it cites
    Liu et al. 2023, which uses the same form and constants).
    """

    blade_profile_power_w: float = 79.86
    """P_1: blade profile power in hover (P_0 in Zeng et al.)."""
    induced_power_w: float = 88.63
    """P_2: induced power in hover (P_i in Zeng et al.)."""
    tip_speed_mps: float = 120.0
    """nu_tip: rotor blade tip speed (U_tip)."""
    mean_induced_velocity_mps: float = 4.03
    """nu_0: mean rotor induced velocity in hover (v_0)."""
    fuselage_drag_ratio: float = 0.6
    """zeta (d_0)."""
    air_density_kg_m3: float = 1.225
    """rho."""
    rotor_solidity: float = 0.05
    """varsigma (s in Zeng et al.)."""
    rotor_disc_area_m2: float = 0.503
    """s: rotor disc area (A in Zeng et al.)."""


def propulsion_power(speed_mps: float, p: RotorcraftParams = RotorcraftParams()) -> float:
    """Eq. 6: propulsion power P^fly (W) of a rotary-wing UAV flying level at `speed_mps`.

    At speed 0 this is the hover power P_1 + P_2.
    """
    v = speed_mps
    blade = p.blade_profile_power_w * (1.0 + 3.0 * v**2 / p.tip_speed_mps**2)
    v0 = p.mean_induced_velocity_mps
    induced = p.induced_power_w * (math.sqrt(1.0 + v**4 / (4.0 * v0**4)) - v**2 / (2.0 * v0**2))
    parasite = (
        0.5
        * p.fuselage_drag_ratio
        * p.air_density_kg_m3
        * p.rotor_solidity
        * p.rotor_disc_area_m2
        * v**3
    )
    return blade + induced + parasite


def hover_power(p: RotorcraftParams = RotorcraftParams()) -> float:
    """Hover power P_1 + P_2 (Section 3.6, below Eq. 6)."""
    return p.blade_profile_power_w + p.induced_power_w
