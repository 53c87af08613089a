"""Baseline policies, all behind `policies.policy.Policy`.

Each takes the environment in its constructor and decides from `env.decision`, the exact
state (the oracle and the greedy need what the observations only summarise). The random
baseline is the exception: it needs nothing but the action spaces and a seed.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from policies.env.assignment import LEADER, Assignment
from policies.env.decision import StageTable, execute
from policies.env.swarm_env import SwarmEnv
from policies.oracle import greedy, solve
from policies.pipeline import decode_without_weights
from policies.policy import Policy
from policies.search import DEFAULT_BUDGET_S, beam_search
from policies.set_actor import PRIOR_COLUMN, decode_tokens


class _StatePolicy:
    """Shared plumbing: choose an `Assignment` for the current decision, emit its actions."""

    def __init__(self, env: SwarmEnv) -> None:
        self.env = env

    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, int]:
        actions = self.choose().to_actions(self.env.decision.n_uavs)
        return {a: actions[i] for i, a in enumerate(self.env.possible_agents) if a in observations}

    def choose(self) -> Assignment:
        raise NotImplementedError


class OraclePolicy(_StatePolicy):
    """The exact optimum of every decision (`policies.oracle.solve`)."""

    def choose(self) -> Assignment:
        return solve(StageTable.build(self.env.decision)).assignment


class GreedyPolicy(_StatePolicy):
    """The paper's greedy benchmark: the best choice at each step on the current state
    (`policies.oracle.greedy`: the pipeline grows one stage at a time, no look-ahead)."""

    def choose(self) -> Assignment:
        return greedy(StageTable.build(self.env.decision)).assignment


class DecoderOnlyPolicy(_StatePolicy):
    """The pipeline decoder with no learned weights (`pipeline.decode_without_weights`): the
    system model's own look-ahead estimate, arg-maxed move by move."""

    def choose(self) -> Assignment:
        return decode_without_weights(self.env.decision)


class SetPriorPolicy(_StatePolicy):
    """The any-swarm policy with its learned correction at zero: every move the arg-max of
    the look-ahead's estimate 0 over the step's tokens (`policies.set_actor`), the share of
    `gdm-set` and `mlp-set` that needs no training."""

    def choose(self) -> Assignment:
        return decode_tokens(self.env.decision, lambda tokens: tokens[:, PRIOR_COLUMN])


class SearchPolicy(_StatePolicy):
    """The anytime beam search (`policies.search`) with a wall-clock budget per decision."""

    def __init__(self, env: SwarmEnv, budget_s: float = DEFAULT_BUDGET_S) -> None:
        super().__init__(env)
        self.budget_s = budget_s

    def choose(self) -> Assignment:
        return beam_search(self.env.decision, self.budget_s).assignment


class BestSinglePolicy(_StatePolicy):
    """Binary assignment: the whole task to the one follower that scores best."""

    def choose(self) -> Assignment:
        state = self.env.decision
        options = [Assignment((u,), (state.n_blocks,)) for u in range(1, state.n_uavs)]
        return max(options, key=lambda a: execute(state, a).utility)


class LeaderOnlyPolicy(_StatePolicy):
    """Local computing: the leader runs every block itself."""

    def choose(self) -> Assignment:
        return Assignment((LEADER,), (self.env.decision.n_blocks,))


class RandomPolicy:
    """Uniform random actions from the agents' spaces, seeded."""

    def __init__(self, env: SwarmEnv, seed: int = 0) -> None:
        self.env = env
        self.rng = np.random.default_rng(seed)

    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, int]:
        return {a: int(self.rng.integers(self.env.action_dims[a])) for a in observations}


BASELINES: dict[str, Callable[[SwarmEnv], Policy]] = {
    "oracle": OraclePolicy,
    "greedy": GreedyPolicy,
    "best-single": BestSinglePolicy,
    "decoder-only": DecoderOnlyPolicy,
    "set-prior": SetPriorPolicy,
    "search": SearchPolicy,
    "leader-only": LeaderOnlyPolicy,
    "random": RandomPolicy,
}
"""Name -> constructor taking the env, for the bench and the evaluation scripts."""
