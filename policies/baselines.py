"""Baseline policies, all behind `policies.policy.Policy`.

Each takes the environment in its constructor and decides from `env.decision`, the exact
state (the oracle and the greedy need what the observations only summarise). The random
baseline is the exception: it needs nothing but the action spaces and a seed.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from policies.env.assignment import LEADER, Assignment
from policies.env.decision import StageTable, execute, terminal_constant
from policies.env.swarm_env import SwarmEnv
from policies.oracle import solve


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
    """The paper's greedy benchmark: the best choice at each step on the current state.

    It builds the pipeline stage by stage: from where the data is, it takes the stage (next
    UAV and how far it runs) after which the assignment, ended there, scores best, and goes
    on while that improves U. No look-ahead, so it can stop early or strand the task behind a
    stage that leaves no good continuation.
    """

    def choose(self) -> Assignment:
        state = self.env.decision
        table = StageTable.build(state)
        g, n_blocks = table.value, state.n_blocks
        const = np.array([terminal_constant(state, b) for b in range(n_blocks + 1)])
        cuts = np.arange(n_blocks + 1)
        channel = (cuts == n_blocks).astype(int)

        # First stage: the leader computes (0, c], or forwards the raw data to follower v.
        local = g[:, LEADER, 0, :, LEADER]  # [channel, c]
        forward = g[:, LEADER, 0, 0, :][:, :, None] + g[:, :, 0, :, LEADER]  # [channel, v, c]
        forward[:, LEADER] = local
        first = forward[channel, :, cuts].T + const  # [v, c]
        u, c = np.unravel_index(int(np.argmax(first)), first.shape)
        best_u = float(first[u, c])
        if best_u <= const[0]:
            return Assignment()
        uavs, ends = [int(u)], [int(c)]
        prefix = np.zeros(2) if u == LEADER else g[:, LEADER, 0, 0, u]
        while ends[-1] < n_blocks:
            a, b = (ends[-2] if len(ends) > 1 else 0), ends[-1]
            hand_on = g[:, uavs[-1], a, b, :][:, :, None] + g[:, :, b, :, LEADER]  # [ch, v, c]
            hand_on[:, [LEADER, *uavs]] = -np.inf
            hand_on[:, :, : b + 1] = -np.inf
            totals = prefix[channel][None, :] + hand_on[channel, :, cuts].T + const
            v, c = np.unravel_index(int(np.argmax(totals)), totals.shape)
            if totals[v, c] <= best_u:
                break
            best_u = float(totals[v, c])
            prefix = prefix + g[:, uavs[-1], a, b, v]
            uavs.append(int(v))
            ends.append(int(c))
        return Assignment(tuple(uavs), tuple(ends))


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


BASELINES = {
    "oracle": OraclePolicy,
    "greedy": GreedyPolicy,
    "best-single": BestSinglePolicy,
    "leader-only": LeaderOnlyPolicy,
    "random": RandomPolicy,
}
"""Name -> constructor taking the env, for the bench and the evaluation scripts."""
