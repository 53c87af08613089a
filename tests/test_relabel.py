"""Follower relabelling: a relabelled expert step is exactly the step the environment, the
oracle and the pipeline features give in the swarm with its followers renumbered."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from policies.env import EnvConfig, SwarmEnv
from policies.env.assignment import Assignment
from policies.env.decision import DecisionState, StageTable
from policies.env.observation import observe
from policies.env.scenario import SwarmState
from policies.oracle import solve
from policies.pipeline import expert_steps
from policies.relabel import follower_orders, relabel
from policies.replay import StepBatch
from policies.system_model import SystemConfig

N = 5
PER_UAV = ("offsets", "tx_power_w", "compute_hz", "memory_bytes", "memory_in_use", "load",
           "battery_j", "energy_j", "backlog_s", "held_bytes")


def renumbered_decision(state: DecisionState, order: np.ndarray) -> DecisionState:
    """UAV i of the result is UAV order[i] of `state`: every (N,) array and both axes of the
    rate matrix gathered."""
    changes = {}
    for f in dataclasses.fields(state):
        value = getattr(state, f.name)
        if isinstance(value, np.ndarray):
            changes[f.name] = value[np.ix_(order, order)] if value.ndim == 2 else value[order]
    return dataclasses.replace(state, **changes)


def renumbered_swarm(swarm: SwarmState, order: np.ndarray) -> SwarmState:
    out = copy.deepcopy(swarm)
    for name in PER_UAV:
        setattr(out, name, getattr(swarm, name)[order])
    out.rate_bps = swarm.rate_bps[np.ix_(order, order)]
    out.decision = renumbered_decision(swarm.decision, order)
    return out


def swarms(count: int, seed: int):
    env = SwarmEnv(EnvConfig(system=SystemConfig(n_uavs=N), models=(("yolov5s", 320),)))
    for k in range(count):
        env.reset(seed=seed * 1000 + k)
        yield env.swarm


def test_the_relabelled_steps_are_the_renumbered_swarms_steps() -> None:
    rng = np.random.default_rng(0)
    pipelines = set()
    for swarm in swarms(12, seed=4):
        state = swarm.decision
        best = solve(StageTable.build(state))
        pipelines.add(len(best.assignment.uavs))
        obs = observe(swarm, 3)
        stored = list(expert_steps(state, best.assignment))
        batch = StepBatch(
            obs=np.stack([obs] * len(stored)),
            actions=np.stack([np.arange(N)] * len(stored)),
            features=np.stack([features for _, _, features, _ in stored]),
            mask=np.stack([mask for _, _, _, mask in stored]),
            label=np.array([label for _, label, _, _ in stored]),
            holder=np.array([step.holder for step, _, _, _ in stored]))
        order = np.concatenate([[0], 1 + rng.permutation(N - 1)])
        got = relabel(batch, np.stack([order] * len(stored)))

        inverse = np.argsort(order)
        other = renumbered_swarm(swarm, order)
        renamed = Assignment(tuple(int(inverse[u]) for u in best.assignment.uavs),
                             best.assignment.split_points)
        assert solve(StageTable.build(other.decision)).utility == pytest.approx(best.utility,
                                                                               abs=1e-12)
        want = list(expert_steps(other.decision, renamed))
        assert np.array_equal(got.obs[0], observe(other, 3))
        assert np.array_equal(got.actions[0], order)
        for k, (step, label, features, mask) in enumerate(want):
            assert got.label[k] == label and got.holder[k] == step.holder
            assert np.array_equal(got.mask[k], mask)
            np.testing.assert_allclose(got.features[k], features, rtol=0, atol=1e-6)
    assert len(pipelines) >= 2, "the states should hold pipelines of several lengths"


def test_follower_orders_keep_the_leader_and_relabel_the_given_share() -> None:
    orders = follower_orders(np.random.default_rng(1), 4000, 9, share=0.5)
    assert (orders[:, 0] == 0).all()
    assert (np.sort(orders, axis=1) == np.arange(9)).all()
    moved = (orders != np.arange(9)).any(axis=1).mean()
    assert moved == pytest.approx(0.5 * (1 - 1 / 40320), abs=0.03)
    assert (follower_orders(np.random.default_rng(1), 50, 9, share=0.0) == np.arange(9)).all()
