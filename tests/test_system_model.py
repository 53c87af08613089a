"""Each equation of the system model on values worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from policies import system_model as sm

W = sm.UtilityWeights()


def test_distance_eq2() -> None:
    # 3-4-12 right triangle in 3-D: sqrt(9 + 16 + 144) = 13
    assert sm.distance([0, 0, 0], [3, 4, 12]) == pytest.approx(13.0)
    assert sm.distance(np.zeros((2, 3)), [[1, 0, 0], [0, 2, 0]]).tolist() == [1.0, 2.0]


def test_ci_path_loss_eq3() -> None:
    # 4 pi * 2.4e9 / 299792458 = 100.60; 20 log10(100.60) = 40.052 dB at 1 m
    assert sm.free_space_reference_loss_db(2.4e9) == pytest.approx(40.052, abs=1e-3)
    # 100 m, n = 2: 40.052 + 10 * 2 * log10(100) = 80.052, plus 3 dB of shadowing
    assert sm.ci_path_loss_db(100.0, 2.4e9, 2.0, 3.0) == pytest.approx(83.052, abs=1e-3)
    # closer than the 1 m reference is clamped to it
    assert sm.ci_path_loss_db(0.1, 2.4e9, 2.0) == pytest.approx(40.052, abs=1e-3)


def test_sinr_eq4_linear_and_paper_variants() -> None:
    noise_mw = 10 ** (-115 / 10)  # -115 dBm = 3.1623e-12 mW
    # 20 dBm - 80 dB = -60 dBm = 1e-6 mW; 1e-6 / 3.1623e-12 = 10^5.5
    assert sm.sinr(20.0, 80.0, 0.0, noise_mw) == pytest.approx(10**5.5)
    # as printed: (20 - 80) / 3.1623e-12 = -1.897e13, a negative "ratio"
    assert sm.sinr(20.0, 80.0, 0.0, noise_mw, "paper") == pytest.approx(-60.0 / noise_mw)
    # interference adds to the noise: 1e-6 / (1e-6 + 1e-6) = 0.5 (noise negligible)
    assert sm.sinr(20.0, 80.0, 1e-6, 0.0) == pytest.approx(1.0)


def test_noise_power_kbt() -> None:
    # 1.380649e-23 * 1e6 Hz * 290 K = 4.0039e-15 W
    assert sm.noise_power_w(1e6) == pytest.approx(4.00388e-15, rel=1e-5)


def test_rate_eq5() -> None:
    # 1 MHz * log2(1 + 3) = 2 Mbit/s; a negative SINR (the paper variant) gives 0
    assert sm.rate_bps(1e6, 3.0) == pytest.approx(2e6)
    assert sm.rate_bps(1e6, -5.0) == 0.0


def test_flight_distance_and_times_eqs6_to_8() -> None:
    # legs (0,0)->(3,4) = 5 and (3,4)->(3,0) = 4
    assert sm.total_distance([(0, 0), (3, 4), (3, 0)]) == pytest.approx(9.0)
    assert sm.total_distance([(1, 1)]) == 0.0
    assert sm.next_target_time(1000.0, 20.0) == pytest.approx(50.0)  # 1000 m / 20 m/s
    assert sm.flight_time(9000.0, 20.0) == pytest.approx(450.0)


def test_latencies_eqs9_to_13() -> None:
    assert sm.await_latency(0.7, 0.5) == pytest.approx(0.2)
    assert sm.transmission_latency(8e6, 2e6) == pytest.approx(4.0)  # 8 Mbit / 2 Mbit/s
    assert sm.transmission_latency(0.0, 0.0) == 0.0  # nothing to send over no link
    # (1e9 + 2e9) cycles / 15e9 cycles/s = 0.2 s
    assert sm.computation_latency([1e9, 2e9], 15e9) == pytest.approx(0.2)
    # T = (0.1 + 0.2) + (0.3 + 0.4); AoI adds 0.05 of waiting
    assert sm.total_latency([0.1, 0.2], [0.3, 0.4]) == pytest.approx(1.0)
    assert sm.aoi([0.05, 0.0], [0.1, 0.2], [0.3, 0.4]) == pytest.approx(1.05)


def test_energies_eqs14_to_18() -> None:
    # 1e-29 * (15e9)^2 * 3e9 cycles = 1e-29 * 2.25e20 * 3e9 = 6.75 J
    assert sm.computation_energy(1e-29, 15e9, [1e9, 2e9]) == pytest.approx(6.75)
    assert sm.transmission_energy(0.1, 4.0) == pytest.approx(0.4)  # 100 mW for 4 s
    assert sm.flight_energy(164.0, 10.0) == pytest.approx(1640.0)
    assert sm.swarm_energy([1.0, 2.0], [0.5], [100.0, 100.0]) == pytest.approx(203.5)


def test_propulsion_power_eq17() -> None:
    assert sm.propulsion_power(0.0) == pytest.approx(79.86 + 88.63)
    assert sm.hover_power() == pytest.approx(168.49)
    # at 20 m/s: blade 79.86 * (1 + 3*400/120^2) = 86.515;
    # induced 88.63 * (sqrt(1 + 20^4 / (4 * 4.03^4)) - 20^2 / (2 * 4.03^2))
    #   = 88.63 * (sqrt(1 + 160000 / 1055.07) - 400 / 32.4818) = 88.63 * 0.04055 = 3.594;
    # parasite 0.5 * 0.6 * 1.225 * 0.05 * 0.503 * 20^3 = 73.94
    assert sm.propulsion_power(20.0) == pytest.approx(86.515 + 3.594 + 73.94, abs=0.01)
    # flying home 2 km at 20 m/s takes 100 s at that power
    assert sm.return_energy(2000.0, 20.0) == pytest.approx(100.0 * sm.propulsion_power(20.0))


def test_utility_terms_eqs19_to_22() -> None:
    assert sm.completion_rate(10, 25) == pytest.approx(0.4)
    assert sm.u1_energy(6.75, 0.4) == pytest.approx(7.15)
    # completed: alpha * 1 - beta * 0.12 s
    assert sm.u2_completion(True, 1.0, 0.12, 25, 0.1, W) == pytest.approx(1.0 - 0.12)
    # not completed: gamma * 10 blocks - beta * tau 0.1 s = 0.2 - 0.1
    assert sm.u2_completion(False, 0.4, 0.12, 10, 0.1, W) == pytest.approx(0.1)
    # [1, 2, 3] around their mean 2: 1 + 0 + 1; around a fixed 1: 0 + 1 + 4
    assert sm.u3_balance([1.0, 2.0, 3.0]) == pytest.approx(2.0)
    assert sm.u3_balance([1.0, 2.0, 3.0], reference_mean=1.0) == pytest.approx(5.0)
    # -0.05 * 7.15 + 1 * 0.88 - 1 * 2 = -0.3575 + 0.88 - 2
    assert sm.utility(7.15, 0.88, 2.0, W) == pytest.approx(-1.4775)
    paper_signs = sm.UtilityWeights(delta=0.05, theta=1.0)
    assert sm.utility(7.15, 0.88, 2.0, paper_signs) == pytest.approx(0.3575 + 0.88 + 2)


def test_constraints_eq23() -> None:
    assert sm.c1_split_points([5, 10, 25], 25)
    assert not sm.c1_split_points([5, 10, 25], 25, paper=True)  # the paper stops at L - 1
    assert not sm.c1_split_points([5, 5], 25)
    assert not sm.c1_split_points([0, 3], 25)
    assert [sm.c2_uav_count(k, 9) for k in (0, 1, 9, 10)] == [False, True, True, False]
    assert sm.c3_memory(100.0, 100.0) and not sm.c3_memory(101.0, 100.0)
    assert sm.c4_energy(1.0, 2.0, 3.0, 6.0) and not sm.c4_energy(1.0, 2.0, 3.0, 5.9)
    # 100 J left, 50 spent: 50 remain, just enough to fly home on 50
    assert sm.c5_return(50.0, 100.0, 50.0) and not sm.c5_return(50.0, 100.0, 50.1)
    assert sm.c6_visits([0, 1, 0]) and not sm.c6_visits([1, 1])
    assert sm.c7_deadline(0.05, 0.05, 0.08, 0.19)
    assert not sm.c7_deadline(0.05, 0.05, 0.1, 0.19)


def test_rewards_eqs33_to_35() -> None:
    # UAV 0 can fly home: delta * u1 = -0.05 * 2; UAV 1 cannot: -sigma * 10 J = -1e-4
    indiv = sm.individual_reward([2.0, 2.0], [1000.0, 10.0], [100.0, 100.0], W)
    assert indiv.tolist() == pytest.approx([-0.1, -1e-4])
    assert sm.group_reward(0.88, 2.0, W) == pytest.approx(0.88 - 2.0)
    # 0.5 * -0.1 + 0.5 * -1.12
    assert sm.reward([-0.1], -1.12, W).tolist() == pytest.approx([-0.61])


def test_table_ii_defaults() -> None:
    c = sm.SystemConfig()
    assert (c.speed_mps, c.compute_hz, c.noise_dbm) == (20.0, 15e9, -115.0)
    assert c.deadline_s == (0.01, 0.2) and c.bandwidth_hz == (1e6, 5e6)
    assert c.tx_power_mw == (50.0, 100.0) and c.task_gb == (0.0, 80.0)
    assert math.isclose(c.cycles_per_flop, 1.0)
