"""The PettingZoo environment: API, determinism, routes, rewards and the calibration that
keeps the split decision non-trivial (default scenario: N = 9, YOLOv5s at 640)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from policies import system_model as sm
from policies.baselines import BestSinglePolicy, OraclePolicy
from policies.env import SwarmEnv, observe
from policies.env.scenario import EnvConfig
from policies.system_model import SystemConfig

MIDDLE_GB = 40.0  # the middle of Table II's [0, 80] GB


def middle_size_env() -> SwarmEnv:
    """Random states whose targets all hold the middle task size."""
    system = replace(SystemConfig(), task_gb=(MIDDLE_GB, MIDDLE_GB))
    return SwarmEnv(replace(EnvConfig(), system=system))


def test_parallel_api() -> None:
    parallel_api_test(SwarmEnv(), num_cycles=200)


def test_spaces_match_the_documented_interface() -> None:
    env = SwarmEnv()
    obs, _ = env.reset(seed=0)
    assert env.possible_agents == [f"uav_{i}" for i in range(9)]
    assert env.n_actions == 26 and set(env.action_dims.values()) == {26}
    assert env.obs_dim == 6 + 13 * 9 + 9 * 9
    for agent, o in obs.items():
        assert o.shape == (env.obs_dim,) and o.dtype == np.float32
        assert np.all(np.abs(o) < 10.0), "observations are scaled to O(1)"
        assert env.observation_space(agent).contains(o)
    assert env.decode({"uav_3": 4, "uav_1": 9}).split_points == (4, 9)


def test_observation_carries_each_link_and_follows_its_rate() -> None:
    """The link block holds W_0 / r_uv / tau_t per (sender, receiver); halving one rate
    doubles exactly that entry and leaves every other feature alone."""
    env = SwarmEnv()
    env.reset(seed=5)
    swarm = env.swarm
    n = 9
    d = swarm.decision
    link_at = 6 + 12 * n  # l, kappa, l_done, tau; 3N; 3N positions; 2 target; 6N additions
    before = observe(swarm, 0)
    want = d.task.cut_bits[0] / d.rate_bps[1, 2] / d.deadline_s
    assert before[0, link_at + 1 * n + 2] == pytest.approx(min(want, 5.0), rel=1e-6)
    assert before[0, link_at + 1 * n + 1] == 0.0  # no link to itself
    rate = d.rate_bps.copy()
    rate[1, 2] /= 2.0
    swarm.decision = replace(d, rate_bps=rate)
    after = observe(swarm, 0)
    changed = np.flatnonzero(np.any(after != before, axis=0))
    assert changed.tolist() == [link_at + 1 * n + 2]
    assert after[0, changed[0]] == pytest.approx(min(2.0 * want, 5.0), rel=1e-6)
    assert np.array_equal(after[:, -n:], np.eye(n, dtype=np.float32))


def test_observation_tracks_compute_time_and_return_energy() -> None:
    env = SwarmEnv()
    env.reset(seed=6)
    d = env.swarm.decision
    o = observe(env.swarm, 0)[3]
    n = 9
    base = 6 + 6 * n
    assert o[base + n:base + 2 * n] == pytest.approx(d.return_energy_j / d.battery_j, rel=1e-6)
    compute = np.minimum(d.task.cum_cycles[-1] / d.compute_hz / d.deadline_s, 5.0)
    assert o[base + 3 * n:base + 4 * n] == pytest.approx(compute, rel=1e-6)
    share = (d.deadline_s - d.backlog_s) / (d.task.cum_cycles[-1] / d.compute_hz)
    assert o[base + 4 * n:base + 5 * n] == pytest.approx(np.clip(share, -5, 5), rel=1e-5)
    memory = np.minimum(d.free_memory_bytes / d.task.cum_memory[-1], 5.0)
    assert o[base + 5 * n:base + 6 * n] == pytest.approx(memory, rel=1e-5)


def rollout(env: SwarmEnv, seed: int, steps: int) -> list[tuple]:
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    trace = []
    for _ in range(steps):
        actions = {a: int(rng.integers(env.n_actions)) for a in env.agents}
        obs, rewards, *_ = env.step(actions)
        trace.append((obs["uav_0"].tobytes(), tuple(rewards.values())))
    return trace


def test_seeded_and_deterministic() -> None:
    env = SwarmEnv()
    assert rollout(env, 3, 30) == rollout(SwarmEnv(), 3, 30)
    assert rollout(env, 3, 30) != rollout(env, 4, 30)


def test_runs_a_route_given_as_plain_data_to_the_end() -> None:
    # the episode starts at the first target, its data collected, and ends back home:
    # 200 m to the second target, then 360.6 m home, 2 m per cycle
    route = [(300.0, 0.0, 10.0), (300.0, 200.0, 60.0)]
    env = SwarmEnv(replace(EnvConfig(), max_cycles=1000), route=route)
    env.reset(seed=1)
    steps, done = 0, False
    while not done:
        _, _, terms, truncs, _ = env.step({a: 0 for a in env.agents})
        steps += 1
        done = all(terms.values()) or all(truncs.values())
    assert all(terms.values()) and not env.agents
    legs = 200.0 + float(np.hypot(300.0, 200.0))
    assert steps == int(np.ceil(legs / (20.0 * 0.1)))


def test_rewards_are_eqs_33_to_35_of_the_outcome() -> None:
    env = SwarmEnv()
    env.reset(seed=5)
    decision = env.decision
    actions = OraclePolicy(env).act({a: None for a in env.agents})
    expected = env.evaluate(env.decode(actions))
    _, rewards, _, _, infos = env.step(actions)
    assert infos["uav_0"]["utility"] == expected.utility
    w = env.config.weights
    left = decision.energy_left_j - expected.energy_j
    indiv = sm.individual_reward(expected.energy_j, left, decision.return_energy_j, w)
    group = sm.group_reward(expected.u2, expected.u3, w)
    assert list(rewards.values()) == pytest.approx(sm.reward(indiv, group, w).tolist())


def test_queues_carry_work_from_one_cycle_to_the_next() -> None:
    idle = replace(EnvConfig(), leader_load=0.0, follower_load=(0.0, 0.0))
    env = SwarmEnv(idle)
    env.reset(seed=0)
    env.swarm.backlog_s[:] = 0.15  # work queued ahead of this cycle's task
    env.step({"uav_0": 25})  # the leader takes the whole task on
    out = env.last_outcome
    assert out.executed.uavs == (0,) and out.busy_s[0] > 0.0
    # one cycle (0.1 s) of the queue is served; no other work arrives at zero load
    assert env.decision.backlog_s.tolist() == pytest.approx(
        np.maximum(0.15 + out.busy_s - 0.1, 0.0).tolist()
    )


def test_best_single_follower_completes_30_to_80_percent_at_the_middle_size() -> None:
    env = middle_size_env()
    done = []
    for seed in range(120):
        obs, _ = env.reset(seed=seed)
        done.append(env.evaluate(env.decode(BestSinglePolicy(env).act(obs))).completed)
    assert 0.30 <= np.mean(done) <= 0.80, np.mean(done)


def test_the_optimal_split_varies_from_state_to_state() -> None:
    env = middle_size_env()
    splits, modes = set(), set()
    for seed in range(30):
        obs, _ = env.reset(seed=seed)
        chosen = env.decode(OraclePolicy(env).act(obs))
        splits.add(chosen.split_points)
        modes.add(chosen.mode(9, 25))
    assert len(splits) >= 8 and {"local", "binary", "partial"} <= modes
