"""The baselines behind the Policy interface, judged against the oracle."""

from __future__ import annotations

import pytest

from policies.baselines import (
    BASELINES,
    BestSinglePolicy,
    GreedyPolicy,
    LeaderOnlyPolicy,
    OraclePolicy,
    RandomPolicy,
)
from policies.env import SwarmEnv
from policies.policy import Policy


@pytest.fixture(scope="module")
def env() -> SwarmEnv:
    return SwarmEnv()


def test_every_baseline_is_a_policy(env: SwarmEnv) -> None:
    obs, _ = env.reset(seed=0)
    for name, make in BASELINES.items():
        policy = make(env)
        assert isinstance(policy, Policy), name
        actions = policy.act(obs)
        assert set(actions) == set(env.agents)
        assert all(env.action_space(a).contains(v) for a, v in actions.items())


def test_nothing_beats_the_oracle_and_greedy_beats_the_simple_ones(env: SwarmEnv) -> None:
    greedy_wins = 0
    for seed in range(25):
        obs, _ = env.reset(seed=seed)
        u = {
            name: env.evaluate(env.decode(make(env).act(obs))).utility
            for name, make in BASELINES.items()
        }
        assert all(value <= u["oracle"] for value in u.values()), u
        greedy_wins += u["greedy"] >= max(u["best-single"], u["leader-only"])
    assert greedy_wins >= 20  # it starts from the best one-stage choice


def test_leader_only_and_best_single_shapes(env: SwarmEnv) -> None:
    obs, _ = env.reset(seed=3)
    local = env.decode(LeaderOnlyPolicy(env).act(obs))
    assert local.uavs == (0,) and local.split_points == (25,)
    single = env.decode(BestSinglePolicy(env).act(obs))
    assert len(single.uavs) == 1 and single.uavs[0] != 0 and single.l_completed == 25
    best = max(
        env.evaluate(env.decode({f"uav_{n}": 25})).utility for n in range(1, env.decision.n_uavs)
    )
    assert env.evaluate(single).utility == best


def test_greedy_extends_stage_by_stage_and_can_trail_the_oracle(env: SwarmEnv) -> None:
    gaps = []
    for seed in range(40):
        obs, _ = env.reset(seed=seed)
        greedy = env.evaluate(env.decode(GreedyPolicy(env).act(obs))).utility
        oracle = env.evaluate(env.decode(OraclePolicy(env).act(obs))).utility
        gaps.append(oracle - greedy)
    assert min(gaps) >= 0.0 and max(gaps) > 0.01  # myopic: it sometimes misses


def test_random_is_seeded(env: SwarmEnv) -> None:
    obs, _ = env.reset(seed=0)
    first = [RandomPolicy(env, seed=5).act(obs) for _ in range(2)]
    assert first[0] == first[1]
    assert RandomPolicy(env, seed=6).act(obs) != first[0]
