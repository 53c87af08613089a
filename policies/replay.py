"""The experience replay buffer of Algorithm 2: joint transitions (O_t, A_t, R_t, O'_t) in numpy.

A ring buffer: once full, the oldest transition is overwritten ("update the experience replay
buffer"). Its arrays are plain numpy so a checkpoint can store them as safetensors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Batch:
    obs: np.ndarray
    """(B, N, obs_dim) float32: every agent's observation."""
    actions: np.ndarray
    """(B, N) int64: every agent's discrete action."""
    rewards: np.ndarray
    """(B, N) float32: r_t^n (Eq. 33)."""
    next_obs: np.ndarray
    dones: np.ndarray
    """(B,) float32: 1 where the episode ended after this step (no bootstrap)."""
    expert: np.ndarray
    """(B, N) int64: the expert's (oracle's) joint action in O_t, -1 where none was asked."""


class ReplayBuffer:
    FIELDS = ("obs", "actions", "rewards", "next_obs", "dones", "expert")

    def __init__(self, capacity: int, n_agents: int, obs_dim: int):
        self.capacity = capacity
        self.obs = np.zeros((capacity, n_agents, obs_dim), np.float32)
        self.actions = np.zeros((capacity, n_agents), np.int64)
        self.rewards = np.zeros((capacity, n_agents), np.float32)
        self.next_obs = np.zeros((capacity, n_agents, obs_dim), np.float32)
        self.dones = np.zeros(capacity, np.float32)
        self.expert = np.full((capacity, n_agents), -1, np.int64)
        self.size = 0
        self.cursor = 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
            next_obs: np.ndarray, done: bool, expert: np.ndarray | None = None) -> None:
        i = self.cursor
        self.obs[i], self.actions[i], self.rewards[i] = obs, actions, rewards
        self.next_obs[i], self.dones[i] = next_obs, float(done)
        self.expert[i] = -1 if expert is None else expert
        self.cursor = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        idx = rng.integers(0, self.size, size=batch_size)
        return Batch(*(getattr(self, f)[idx] for f in self.FIELDS))

    def arrays(self) -> dict[str, np.ndarray]:
        """The filled part, for a checkpoint (see `policies.checkpoint`)."""
        return {f: getattr(self, f)[: self.size] for f in self.FIELDS}

    def restore(self, arrays: dict[str, np.ndarray], cursor: int) -> None:
        size = len(arrays["dones"])
        for f in self.FIELDS:
            getattr(self, f)[:size] = arrays[f]
        self.size, self.cursor = size, cursor
