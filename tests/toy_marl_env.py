"""A tiny PettingZoo ParallelEnv with a known optimum, to test the learners without the real env.

Each step draws a context k; agent n observes one-hot(k) and is paid 1 for action (k + n) mod A,
plus a group bonus of 1 for everyone when all agents are right. The optimum pays N + N per step
in total, i.e. 2 per agent per step.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv


class MatchingGame(ParallelEnv):
    metadata = {"name": "matching_game_v0"}

    def __init__(self, n_agents: int = 3, n_actions: int = 4, horizon: int = 5):
        self.possible_agents = [f"uav_{i}" for i in range(n_agents)]
        self.n_actions, self.horizon = n_actions, horizon
        self._rng = np.random.default_rng(0)
        self.agents: list[str] = []

    def observation_space(self, agent: str) -> spaces.Box:
        return spaces.Box(0.0, 1.0, shape=(self.n_actions,), dtype=np.float32)

    def action_space(self, agent: str) -> spaces.Discrete:
        return spaces.Discrete(self.n_actions)

    def _observe(self) -> dict[str, np.ndarray]:
        self._k = int(self._rng.integers(self.n_actions))
        one_hot = np.eye(self.n_actions, dtype=np.float32)[self._k]
        return {a: one_hot.copy() for a in self.agents}

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.agents = list(self.possible_agents)
        self._t = 0
        return self._observe(), {a: {} for a in self.agents}

    def step(self, actions: dict[str, int]):
        right = [actions[a] == (self._k + n) % self.n_actions for n, a in enumerate(self.agents)]
        bonus = 1.0 if all(right) else 0.0
        rewards = {a: float(r) + bonus for a, r in zip(self.agents, right, strict=True)}
        infos = {a: {"utility": sum(right) + bonus * len(right)} for a in self.agents}
        self._t += 1
        done = self._t >= self.horizon
        terms = {a: False for a in self.agents}
        truncs = {a: done for a in self.agents}
        obs = self._observe()
        if done:
            self.agents = []
        return obs, rewards, terms, truncs, infos
