"""`SwarmEnv`: the task-assignment problem as a PettingZoo ParallelEnv (Sec. 6.3).

Agents are the UAVs (`uav_0` is the leader); one step is one synchronisation cycle, in which
the leader issues one DNN task and every agent names the cut it runs up to (0 = sit out).
Rewards are Eqs. 33-35. The decision state, the exact scoring and the dynamics live in
`decision` and `scenario`; this module only translates to and from the agents' dicts.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from policies import system_model as sm
from policies.env.assignment import Assignment
from policies.env.decision import DecisionState, Outcome, execute
from policies.env.observation import observation_dim, observe
from policies.env.scenario import EnvConfig, RouteTargets, SwarmState, load_profiles, random_route


class SwarmEnv(ParallelEnv):
    """Split-inference task assignment for a UAV swarm.

    `route`: targets as (east_m, north_m, task_gb) in visiting order (the planner's output);
    None draws a random route per episode and starts it at a random point with partly
    drained batteries (training). Seeded through `reset(seed=...)`; deterministic after that.
    """

    metadata = {"name": "swarm_split_inference_v0", "is_parallelizable": True}

    def __init__(self, config: EnvConfig | None = None, route: RouteTargets | None = None) -> None:
        self.config = config = config or EnvConfig()
        self.route = None if route is None else np.asarray(route, dtype=float).reshape(-1, 3)
        if self.route is not None and len(self.route) == 0:
            raise ValueError("a route needs at least one target")
        self.profiles = load_profiles(config)
        n = config.system.n_uavs
        self.possible_agents = [f"uav_{i}" for i in range(n)]
        self.agents: list[str] = []
        self.n_actions = max(len(p.blocks) for p in self.profiles) + 1
        self.obs_dim = observation_dim(n)
        self.action_dims = {a: self.n_actions for a in self.possible_agents}
        self._action_space = spaces.Discrete(self.n_actions)
        self._observation_space = spaces.Box(-np.inf, np.inf, (self.obs_dim,), np.float32)
        self._rng = np.random.default_rng()
        self.swarm: SwarmState | None = None
        self.last_outcome: Outcome | None = None

    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_space

    def action_space(self, agent: str) -> spaces.Discrete:
        return self._action_space

    @property
    def decision(self) -> DecisionState:
        """The state the current decision is made in (for the oracle and the baselines)."""
        if self.swarm is None:
            raise RuntimeError("call reset() first")
        return self.swarm.decision

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        route = self.route if self.route is not None else random_route(self._rng, self.config)
        self.swarm = SwarmState(self.config, route, self._rng, self.profiles)
        if self.route is None:
            self.swarm.randomise_start()
        self.swarm.new_task()
        self.agents = list(self.possible_agents)
        self.last_outcome = None
        return self._observations(0), {a: {} for a in self.agents}

    def decode(self, actions: Mapping[str, int]) -> Assignment:
        """The joint action (missing agents sit out) as the pipeline it asks for."""
        joint = [int(actions.get(a, 0)) for a in self.possible_agents]
        return Assignment.from_actions(joint, self.decision.n_blocks)

    def evaluate(self, assignment: Assignment) -> Outcome:
        """What `assignment` would achieve in the current decision (the state is unchanged)."""
        return execute(self.decision, assignment)

    def step(self, actions: Mapping[str, int]) -> tuple[
            dict[str, np.ndarray], dict[str, float], dict[str, bool], dict[str, bool],
            dict[str, dict[str, Any]]]:
        swarm = self.swarm
        if swarm is None or not self.agents:
            raise RuntimeError("call reset() before step()")
        decision = swarm.decision
        outcome = execute(decision, self.decode(actions))
        rewards = self._rewards(decision, outcome)
        done = swarm.advance(outcome)
        truncated = swarm.cycle >= self.config.max_cycles
        if not done:
            swarm.new_task()
        self.last_outcome = outcome
        info = {
            "utility": outcome.utility,
            "aoi_s": outcome.aoi_s,
            "completed": outcome.completed,
            "l_completed": outcome.executed.l_completed,
            "split_points": outcome.executed.split_points,
            "uavs": outcome.executed.uavs,
        }
        observations = self._observations(outcome.executed.l_completed)
        terms = {a: done for a in self.agents}
        truncs = {a: truncated and not done for a in self.agents}
        infos = {a: dict(info) for a in self.agents}
        rewards_d = {a: float(rewards[i]) for i, a in enumerate(self.agents)}
        if done or truncated:
            self.agents = []
        return observations, rewards_d, terms, truncs, infos

    def _rewards(self, decision: DecisionState, outcome: Outcome) -> np.ndarray:
        """Eqs. 33-35 for every agent."""
        w = self.config.weights
        remaining = decision.energy_left_j - outcome.energy_j
        indiv = sm.individual_reward(outcome.energy_j, remaining, decision.return_energy_j, w)
        return sm.reward(indiv, sm.group_reward(outcome.u2, outcome.u3, w), w)

    def _observations(self, l_completed: int) -> dict[str, np.ndarray]:
        """Each agent's row of `observe` (Eq. 32 plus what the oracle needs, O(1) scaled)."""
        assert self.swarm is not None
        rows = observe(self.swarm, l_completed)
        return {a: rows[i] for i, a in enumerate(self.agents)}

    def render(self) -> None:
        return None

    def close(self) -> None:
        return None
