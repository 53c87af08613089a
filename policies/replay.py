"""The experience replay buffer of Algorithm 2: joint transitions (O_t, A_t, R_t, O'_t) in numpy.

A ring buffer: once full, the oldest transition is overwritten ("update the experience replay
buffer"). Its arrays are plain numpy so a checkpoint can store them as safetensors.

With the pipeline decoder (`policies.pipeline`) each transition also keeps the expert's
decoding steps (features, mask, label): their features come from the system model's stage
terms, which cannot be rebuilt from the stored observations. They sit in their own ring,
each pointing at its transition; a step whose transition has been overwritten is skipped.
"""

from __future__ import annotations

from collections.abc import Sequence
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
    next_actions: np.ndarray
    """(B, N) int64: the actor's greedy joint action in O'_t where it was recorded (the
    pipeline decoder's critic target), else -1."""


@dataclass
class StepBatch:
    """Expert decoding steps with the joint transition each was taken in."""

    obs: np.ndarray
    """(B, N, obs_dim) float32: the transition's observations."""
    actions: np.ndarray
    """(B, N) int64: the joint action taken in that transition (the critic's a_-n)."""
    features: np.ndarray
    """(B, N, context) float32: `policies.pipeline.step_features`."""
    mask: np.ndarray
    """(B, N, L+1) bool: the moves allowed at the step."""
    label: np.ndarray
    """(B,) int64: the expert's move, v * (L+1) + b."""
    holder: np.ndarray
    """(B,) int64: the agent deciding (its action is the b of the move)."""


class StepBuffer:
    """Ring of expert decoding steps, each tagged with its transition's slot and write count."""

    FIELDS = ("features", "mask", "label", "holder", "slot", "written")

    def __init__(self, capacity: int, n_agents: int, context: int, n_actions: int):
        self.capacity = capacity
        self.features = np.zeros((capacity, n_agents, context), np.float32)
        self.mask = np.zeros((capacity, n_agents, n_actions), bool)
        self.label = np.zeros(capacity, np.int64)
        self.holder = np.zeros(capacity, np.int64)
        self.slot = np.zeros(capacity, np.int64)
        self.written = np.full(capacity, -1, np.int64)
        self.size = 0
        self.cursor = 0

    def add(self, slot: int, written: int, features: np.ndarray, mask: np.ndarray, label: int,
            holder: int) -> None:
        i = self.cursor
        self.features[i], self.mask[i], self.label[i], self.holder[i] = (
            features, mask, label, holder)
        self.slot[i], self.written[i] = slot, written
        self.cursor = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)


class ReplayBuffer:
    BATCH_FIELDS = ("obs", "actions", "rewards", "next_obs", "dones", "expert", "next_actions")
    """`Batch`'s fields, in order."""
    FIELDS = (*BATCH_FIELDS, "written")
    """Everything a checkpoint stores per slot."""

    def __init__(self, capacity: int, n_agents: int, obs_dim: int,
                 steps: StepBuffer | None = None):
        self.capacity = capacity
        self.obs = np.zeros((capacity, n_agents, obs_dim), np.float32)
        self.actions = np.zeros((capacity, n_agents), np.int64)
        self.rewards = np.zeros((capacity, n_agents), np.float32)
        self.next_obs = np.zeros((capacity, n_agents, obs_dim), np.float32)
        self.dones = np.zeros(capacity, np.float32)
        self.expert = np.full((capacity, n_agents), -1, np.int64)
        self.next_actions = np.full((capacity, n_agents), -1, np.int64)
        self.written = np.full(capacity, -1, np.int64)
        """Per slot: how many transitions had been added before it (a step's validity check)."""
        self.steps = steps
        self.size = 0
        self.cursor = 0
        self.count = 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
            next_obs: np.ndarray, done: bool, expert: np.ndarray | None = None,
            steps: Sequence[tuple[np.ndarray, np.ndarray, int, int]] = (),
            next_actions: np.ndarray | None = None) -> None:
        """One transition; `steps` are its expert decoding steps (features, mask, label,
        holder), kept only when the buffer has a `StepBuffer`."""
        i = self.cursor
        self.obs[i], self.actions[i], self.rewards[i] = obs, actions, rewards
        self.next_obs[i], self.dones[i] = next_obs, float(done)
        self.expert[i] = -1 if expert is None else expert
        self.next_actions[i] = -1 if next_actions is None else next_actions
        self.written[i] = self.count
        if self.steps is not None:
            for features, mask, label, holder in steps:
                self.steps.add(i, self.count, features, mask, label, holder)
        self.count += 1
        self.cursor = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        idx = rng.integers(0, self.size, size=batch_size)
        return Batch(*(getattr(self, f)[idx] for f in self.BATCH_FIELDS))

    def sample_steps(self, batch_size: int, rng: np.random.Generator) -> StepBatch | None:
        """Expert steps whose transition is still in the buffer (None if there are none)."""
        steps = self.steps
        if steps is None or steps.size == 0:
            return None
        live = np.flatnonzero(self.written[steps.slot[: steps.size]] == steps.written[: steps.size])
        if live.size == 0:
            return None
        idx = live[rng.integers(0, live.size, size=batch_size)]
        slot = steps.slot[idx]
        return StepBatch(self.obs[slot], self.actions[slot], steps.features[idx],
                         steps.mask[idx], steps.label[idx], steps.holder[idx])

    def arrays(self) -> dict[str, np.ndarray]:
        """The filled part, for a checkpoint (see `policies.checkpoint`)."""
        out = {f: getattr(self, f)[: self.size] for f in self.FIELDS}
        if self.steps is not None:
            out |= {f"steps.{f}": getattr(self.steps, f)[: self.steps.size]
                    for f in StepBuffer.FIELDS}
        return out

    def restore(self, arrays: dict[str, np.ndarray], cursor: int, count: int,
                steps_cursor: int = 0) -> None:
        size = len(arrays["dones"])
        for f in self.FIELDS:
            getattr(self, f)[:size] = arrays[f]
        self.size, self.cursor, self.count = size, cursor, count
        if self.steps is not None:
            n = len(arrays["steps.label"])
            for f in StepBuffer.FIELDS:
                getattr(self.steps, f)[:n] = arrays[f"steps.{f}"]
            self.steps.size, self.steps.cursor = n, steps_cursor
