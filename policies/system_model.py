"""The paper's system model (Sections 3, 4 and the reward of Section 6.3) as pure functions.

One function per equation; each docstring names its number in the paper as compiled (the
equations counted in order: Eq. 2 is the distance, Eq. 17 the propulsion power, Eq. 32 the
observation). The functions take scalars or numpy arrays alike, so the environment calls them
on whole matrices. Defaults come from Table II (`SystemConfig`); choices the paper leaves open
are recorded in docs/system-model.md, with the paper's variant selectable where it differs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

SPEED_OF_LIGHT_MPS = 299_792_458.0
BOLTZMANN_J_PER_K = 1.380649e-23

SinrVariant = Literal["linear", "paper"]
ComputeUnits = Literal["flops", "cycles_per_bit"]


@dataclass(frozen=True)
class UtilityWeights:
    """Weights of the utility (Eq. 19-22) and the reward (Eq. 33-35).

    The paper maximises U = delta*u1 + epsilon*u2 + theta*u3 with u1 an energy and u3 a
    variance; we keep its formula and make delta and theta negative, so energy and imbalance
    are penalised. Scales put each term at O(0.1-1) for the default scenario.
    """

    alpha: float = 1.0
    """Weight of the completion rate eta in u2 (a completed task scores alpha - beta*AoI)."""
    beta: float = 1.0
    """Per second of AoI (completed) or of tau_max (not completed) in u2."""
    gamma: float = 0.02
    """Per completed block of an incomplete task in u2 (YOLOv5s, L = 25: at most 0.5)."""
    delta: float = -0.05
    """Per joule of computation and transmission energy (u1)."""
    epsilon: float = 1.0
    """Weight of u2."""
    theta: float = -1.0
    """Per unit of u3, the spread of remaining energy as fractions of the battery."""
    sigma: float = 1e-5
    """Per joule of remaining energy in the individual reward of a UAV that cannot return."""
    vartheta: float = 0.5
    """Share of the individual reward in r_t^n (Eq. 35)."""


@dataclass(frozen=True)
class SystemConfig:
    """Constants of the system model; Table II where it gives them (ranges are sampled).

    Deviations from Table II, all calibrated and explained in docs/system-model.md, are
    marked "calibrated".
    """

    n_uavs: int = 9
    """N, leader included (Table II: [5, 10]; the paper's scenario flies nine)."""
    speed_mps: float = 20.0
    """nu, the swarm's cruise speed."""
    tx_power_mw: tuple[float, float] = (50.0, 100.0)
    """P_n, drawn per UAV."""
    bandwidth_hz: tuple[float, float] = (1e6, 5e6)
    """B_n, drawn per UAV (the sender's bandwidth sets the link's)."""
    noise_dbm: float = -115.0
    """P_N (Table II gives it directly; `noise_power_w` is the kBT form)."""
    interference_mw: float = 0.0
    """P_I: not in Table II; links in a formation use separate channels."""
    sinr_variant: SinrVariant = "linear"
    """How Eq. 4 mixes dB and linear units (see `sinr`)."""
    carrier_hz: float = 2.4e9
    """Radio frequency f of the CI model: not in Table II, the 2.4 GHz ISM band."""
    path_loss_exponent: float = 2.0
    """n_CI: 2 is free space, right for air-to-air line of sight."""
    shadow_sigma_db: float = 2.0
    """Standard deviation of the shadow fading xi, drawn per link and episode."""
    compute_hz: float = 15e9
    """f_n, cycles per second (Table II: 15 Gcycles/s)."""
    compute_units: ComputeUnits = "flops"
    """c from the profiles' FLOPs (`cycles_per_flop`) or Table II's cycles per input bit."""
    cycles_per_flop: float = 1.0
    """At 1, YOLOv5s needs 418 cycles per input bit: inside Table II's [50, 500]."""
    cycles_per_bit: tuple[float, float] = (50.0, 500.0)
    """Table II's c, used when compute_units is "cycles_per_bit"."""
    energy_efficiency: float = 1e-29
    """k_0 of Eq. 14 (not in Table II): 34 W while computing at 15 GHz (calibrated)."""
    memory_bytes: tuple[float, float] = (100e6, 500e6)
    """m_n^threshold, drawn per UAV: Table II's [100, 500] read as MB (calibrated)."""
    deadline_s: tuple[float, float] = (0.01, 0.2)
    """tau_max, drawn per task (Table II: [10, 200] ms)."""
    task_gb: tuple[float, float] = (0.0, 80.0)
    """l_q, data collected at a target (Table II: [0, 80] GB)."""
    battery_j: float = 500e3
    """e_n^threshold of a full battery (139 Wh, a 5-8 kg quadrotor): not in Table II."""


@dataclass(frozen=True)
class RotorcraftParams:
    """Constants of the rotary-wing propulsion power model (Eq. 17).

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


def distance(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Eq. 2: Euclidean distance d between positions [x, y, z] (last axis), in metres."""
    diff = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    return np.sqrt(np.sum(diff * diff, axis=-1))


def free_space_reference_loss_db(carrier_hz: float, reference_m: float = 1.0) -> float:
    """PL_FS,ref(f) of Eq. 3: free-space loss over the 1 m reference distance."""
    return 20.0 * math.log10(4.0 * math.pi * reference_m * carrier_hz / SPEED_OF_LIGHT_MPS)


def ci_path_loss_db(
    distance_m: ArrayLike, carrier_hz: float, exponent: float, shadow_db: ArrayLike = 0.0
) -> NDArray[np.float64]:
    """Eq. 3: close-in free-space reference path loss PL_CI (dB) over `distance_m` >= 1 m."""
    d = np.maximum(np.asarray(distance_m, dtype=float), 1.0)
    return free_space_reference_loss_db(carrier_hz) + 10.0 * exponent * np.log10(d) + shadow_db


def noise_power_w(bandwidth_hz: float, temperature_k: float = 290.0) -> float:
    """P_N = k B T (below Eq. 4), in watts."""
    return BOLTZMANN_J_PER_K * bandwidth_hz * temperature_k


def dbm_to_mw(dbm: ArrayLike) -> NDArray[np.float64]:
    return np.power(10.0, np.asarray(dbm, dtype=float) / 10.0)


def sinr(
    tx_power_dbm: ArrayLike,
    path_loss_db: ArrayLike,
    interference_mw: float,
    noise_mw: float,
    variant: SinrVariant = "linear",
) -> NDArray[np.float64]:
    """Eq. 4: SINR between two UAVs (linear ratio).

    "linear": the received power P_n - PL, taken from dBm to mW, over P_I + P_N in mW (the
    physical reading). "paper": Eq. 4 as printed, the dB difference divided by the linear
    P_I + P_N; it is negative whenever the received power is below 0 dBm, and `rate` then
    gives 0.
    """
    received_dbm = np.asarray(tx_power_dbm, dtype=float) - np.asarray(path_loss_db, dtype=float)
    if variant == "paper":
        return received_dbm / (interference_mw + noise_mw)
    return dbm_to_mw(received_dbm) / (interference_mw + noise_mw)


def rate_bps(bandwidth_hz: ArrayLike, sinr_linear: ArrayLike) -> NDArray[np.float64]:
    """Eq. 5: Shannon rate r = B log2(1 + SINR) in bit/s (0 for a non-positive SINR)."""
    return np.asarray(bandwidth_hz, dtype=float) * np.log2(1.0 + np.maximum(sinr_linear, 0.0))


def total_distance(points: Sequence[Sequence[float]]) -> float:
    """Eq. 6: D_total, the sum of the legs between consecutive route points (metres)."""
    pts = np.asarray(points, dtype=float)
    return float(np.sum(distance(pts[1:], pts[:-1]))) if len(pts) > 1 else 0.0


def next_target_time(leg_m: ArrayLike, speed_mps: float) -> NDArray[np.float64]:
    """Eq. 7: t_next = D^{q(q), q(q+1)} / nu, the flight time to the next target."""
    return np.asarray(leg_m, dtype=float) / speed_mps


def flight_time(total_distance_m: float, speed_mps: float) -> float:
    """Eq. 8: t_fly = D_total / nu."""
    return total_distance_m / speed_mps


def await_latency(processed_at_s: ArrayLike, generated_at_s: ArrayLike) -> NDArray[np.float64]:
    """Eq. 9: t_await = T_i' - T_i, from the moment a (sub)task exists on a UAV to the moment
    that UAV starts on it."""
    return np.asarray(processed_at_s, dtype=float) - np.asarray(generated_at_s, dtype=float)


def transmission_latency(bits: ArrayLike, rate: ArrayLike) -> NDArray[np.float64]:
    """Eq. 10: t_trans = W / r (0 for nothing to send; inf over a dead link)."""
    w = np.asarray(bits, dtype=float)
    r = np.asarray(rate, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(w > 0, w / r, 0.0)


def computation_latency(cycles: ArrayLike, compute_hz: ArrayLike) -> NDArray[np.float64]:
    """Eq. 11: t_comp = sum over the stage's blocks of c_l / f_n (last axis = blocks)."""
    return np.sum(np.asarray(cycles, dtype=float), axis=-1) / np.asarray(compute_hz, dtype=float)


def total_latency(trans_s: ArrayLike, comp_s: ArrayLike) -> float:
    """Eq. 12: the latency T of the task, summed over its stages (no waiting)."""
    return float(np.sum(trans_s) + np.sum(comp_s))


def aoi(await_s: ArrayLike, trans_s: ArrayLike, comp_s: ArrayLike) -> float:
    """Eq. 13: AoI, the sum over stages of waiting, transmission and computation latency."""
    return float(np.sum(await_s) + np.sum(trans_s) + np.sum(comp_s))


def computation_energy(
    energy_efficiency: float, compute_hz: ArrayLike, cycles: ArrayLike
) -> NDArray[np.float64]:
    """Eq. 14: e_comp = k_0 f_n^2 times the stage's cycles (last axis = blocks), in joules."""
    f = np.asarray(compute_hz, dtype=float)
    return energy_efficiency * f * f * np.sum(np.asarray(cycles, dtype=float), axis=-1)


def transmission_energy(tx_power_w: ArrayLike, trans_s: ArrayLike) -> NDArray[np.float64]:
    """Eq. 15: e_trans = P_n t_trans, in joules."""
    return np.asarray(tx_power_w, dtype=float) * np.asarray(trans_s, dtype=float)


def flight_energy(propulsion_w: ArrayLike, fly_s: ArrayLike) -> NDArray[np.float64]:
    """Eq. 16: e_fly = P_fly t_fly, in joules."""
    return np.asarray(propulsion_w, dtype=float) * np.asarray(fly_s, dtype=float)


def propulsion_power(speed_mps: float, p: RotorcraftParams = RotorcraftParams()) -> float:
    """Eq. 17: propulsion power P^fly (W) of a rotary-wing UAV flying level at `speed_mps`.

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
    """Hover power P_1 + P_2 (Section 3.6, below Eq. 17)."""
    return p.blade_profile_power_w + p.induced_power_w


def return_energy(
    distance_home_m: ArrayLike, speed_mps: float, p: RotorcraftParams = RotorcraftParams()
) -> NDArray[np.float64]:
    """e^rendez of C5 and Eq. 33: flight energy to fly `distance_home_m` back at cruise speed."""
    return flight_energy(
        propulsion_power(speed_mps, p), next_target_time(distance_home_m, speed_mps)
    )


def swarm_energy(comp_j: ArrayLike, trans_j: ArrayLike, fly_j: ArrayLike) -> float:
    """Eq. 18: E, the swarm's total computation, transmission and flight energy."""
    return float(np.sum(comp_j) + np.sum(trans_j) + np.sum(fly_j))


def completion_rate(l_completed: ArrayLike, n_blocks: int) -> NDArray[np.float64]:
    """eta = l_completed / l_kappa (Section 4), the share of the model's blocks run."""
    return np.asarray(l_completed, dtype=float) / n_blocks


def u1_energy(comp_j: ArrayLike, trans_j: ArrayLike) -> NDArray[np.float64]:
    """Eq. 20: u1 = e_comp + e_trans (per UAV; summed over the swarm in U)."""
    return np.asarray(comp_j, dtype=float) + np.asarray(trans_j, dtype=float)


def u2_completion(
    completed: bool,
    eta: float,
    aoi_s: float,
    l_completed: int,
    deadline_s: float,
    w: UtilityWeights = UtilityWeights(),
) -> float:
    """Eq. 21: alpha eta - beta AoI for a completed task, else gamma l_completed - beta tau."""
    if completed:
        return w.alpha * eta - w.beta * aoi_s
    return w.gamma * l_completed - w.beta * deadline_s


def u3_balance(remaining: ArrayLike, reference_mean: float | None = None) -> float:
    """Eq. 22: u3 = sum_n (x_n - mean x)^2 over the remaining energies x_n = e^thr_n - e_n.

    `reference_mean` replaces the mean of `remaining` itself (the paper's form) by a fixed
    one; the environment passes the swarm's mean at the start of the cycle, which makes u3 a
    sum of per-UAV terms that the oracle's dynamic programme can add up stage by stage.
    """
    x = np.asarray(remaining, dtype=float)
    mean = float(np.mean(x)) if reference_mean is None else reference_mean
    return float(np.sum((x - mean) ** 2))


def utility(u1: float, u2: float, u3: float, w: UtilityWeights = UtilityWeights()) -> float:
    """Eq. 19: U = delta u1 + epsilon u2 + theta u3."""
    return w.delta * u1 + w.epsilon * u2 + w.theta * u3


def c1_split_points(split_points: Sequence[int], n_blocks: int, paper: bool = False) -> bool:
    """C1 (Eq. 23a): split points strictly increase inside the model.

    Ours are stage ends, the last of which may be L (the task completes) or less (it stops
    early); the paper's `paper=True` form bounds the interior split points by L - 1.
    """
    upper = n_blocks - 1 if paper else n_blocks
    pts = list(split_points)
    return all(1 <= p <= upper for p in pts) and all(
        a < b for a, b in zip(pts, pts[1:], strict=False)
    )


def c2_uav_count(n_stages: int, n_uavs: int) -> bool:
    """C2 (Eq. 23b): a task uses between 1 and N UAVs."""
    return 1 <= n_stages <= n_uavs


def c3_memory(
    stage_memory_bytes: ArrayLike, memory_threshold_bytes: ArrayLike
) -> NDArray[np.bool_]:
    """C3 (Eq. 23c): the memory of a stage's blocks fits in the UAV's free memory."""
    return np.asarray(stage_memory_bytes) <= np.asarray(memory_threshold_bytes)


def c4_energy(
    comp_j: ArrayLike, trans_j: ArrayLike, fly_j: ArrayLike, energy_threshold_j: ArrayLike
) -> NDArray[np.bool_]:
    """C4 (Eq. 23d): e_comp + e_trans + e_fly <= e_threshold."""
    spent = np.asarray(comp_j) + np.asarray(trans_j) + np.asarray(fly_j)
    return spent <= np.asarray(energy_threshold_j)


def c5_return(
    rendez_j: ArrayLike, energy_threshold_j: ArrayLike, spent_j: ArrayLike
) -> NDArray[np.bool_]:
    """C5 (Eq. 23e): what is left after the step still covers the flight home."""
    return np.asarray(rendez_j) <= np.asarray(energy_threshold_j) - np.asarray(spent_j)


def c6_visits(visited: Sequence[int]) -> bool:
    """C6 (Eq. 23f) as printed: sum_q phi_q = 1, one target visited per decision epoch."""
    return sum(visited) == 1


def c7_deadline(
    await_s: ArrayLike, trans_s: ArrayLike, comp_s: ArrayLike, deadline_s: ArrayLike
) -> NDArray[np.bool_]:
    """C7 (Eq. 23g): each stage's t_await + t_trans + t_comp stays within tau."""
    return np.asarray(await_s) + np.asarray(trans_s) + np.asarray(comp_s) <= np.asarray(deadline_s)


def individual_reward(
    u1_j: ArrayLike,
    remaining_j: ArrayLike,
    rendez_j: ArrayLike,
    w: UtilityWeights = UtilityWeights(),
) -> NDArray[np.float64]:
    """Eq. 33: delta u1 while the UAV can still fly home, else -sigma (e^thr - e_n)."""
    remaining = np.asarray(remaining_j, dtype=float)
    can_return = remaining >= np.asarray(rendez_j, dtype=float)
    return np.where(can_return, w.delta * np.asarray(u1_j, dtype=float), -w.sigma * remaining)


def group_reward(u2: float, u3: float, w: UtilityWeights = UtilityWeights()) -> float:
    """Eq. 34: r^group = epsilon u2 + theta u3, shared by every agent."""
    return w.epsilon * u2 + w.theta * u3


def reward(
    individual: ArrayLike, group: float, w: UtilityWeights = UtilityWeights()
) -> NDArray[np.float64]:
    """Eq. 35: r_t^n = vartheta r^indiv + (1 - vartheta) r^group."""
    return w.vartheta * np.asarray(individual, dtype=float) + (1.0 - w.vartheta) * group
