"""The dynamic programme against exhaustive enumeration, and against the environment."""

from __future__ import annotations

import numpy as np
import pytest

from policies.env.assignment import Assignment
from policies.env.decision import StageTable, execute
from policies.env.scenario import EnvConfig, SwarmState, random_route
from policies.oracle import brute_force, solve
from policies.profile import BlockProfile, ModelProfile
from policies.system_model import SystemConfig


def synthetic_profile(rng: np.random.Generator, n_blocks: int) -> ModelProfile:
    """A YOLO-like chain: ~0.7 GFLOP per block, cut tensors around the input's size."""
    input_bytes = 4_915_200
    blocks = tuple(
        BlockProfile(
            name=f"b{i}",
            flops=int(rng.uniform(0.2, 2.0) * 16e9 / n_blocks),
            params=1000,
            param_bytes=int(rng.uniform(0.1, 5.0) * 1e6),
            activation_bytes=int(rng.uniform(2, 20) * 1e6),
            out_bytes=0,
            cut_bytes=int(input_bytes * rng.uniform(0.2, 2.0)),
        )
        for i in range(n_blocks)
    )
    return ModelProfile("synthetic", 640, input_bytes, blocks)


def random_state(seed: int, n_uavs: int, n_blocks: int, task_gb: float) -> StageTable:
    rng = np.random.default_rng(seed)
    config = EnvConfig(system=SystemConfig(n_uavs=n_uavs))
    route = random_route(rng, config)
    route[:, 2] = task_gb
    swarm = SwarmState(config, route, rng, (synthetic_profile(rng, n_blocks),))
    swarm.randomise_start()
    swarm.new_task()
    return StageTable.build(swarm.decision)


CASES = [(seed, 4 + seed % 2, 6 + seed % 3, (20.0, 40.0, 60.0)[seed % 3]) for seed in range(18)]


@pytest.mark.parametrize(("seed", "n_uavs", "n_blocks", "task_gb"), CASES)
def test_dp_matches_brute_force(seed: int, n_uavs: int, n_blocks: int, task_gb: float) -> None:
    table = random_state(seed, n_uavs, n_blocks, task_gb)
    dp, exhaustive = solve(table), brute_force(table)
    assert dp.utility == exhaustive.utility  # the same sums in the same order: bit for bit
    assert execute(table.state, dp.assignment).utility == dp.utility


def test_small_cases_are_not_all_trivial() -> None:
    """The agreement above must cover real pipelines, not just 'do nothing'."""
    modes = {solve(random_state(*case)).assignment.mode(case[1], case[2]) for case in CASES}
    assert {"partial", "binary"} <= modes or {"partial", "local"} <= modes
    assert len(modes) >= 3


def test_no_assignment_beats_the_oracle() -> None:
    rng = np.random.default_rng(7)
    for seed in range(4):
        table = random_state(100 + seed, 5, 8, 40.0)
        best = solve(table).utility
        for _ in range(300):
            actions = rng.integers(0, 9, size=5)
            outcome = execute(table.state, Assignment.from_actions(actions.tolist(), 8))
            assert outcome.utility <= best
