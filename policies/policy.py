"""The one interface every task-assignment policy implements, learned or not.

A policy maps each agent's observation (Eq. 32, a flat float32 vector) to that agent's
discrete action (`Discrete(L+1)`: 0 = sit out, c = run the blocks up to cut c; see
`policies.env.assignment`). Policies that need more than the observations (the oracle and the
baselines read the exact decision state) take the environment in their constructor and read
`env.decision` when `act` is called, so the calling loop is the same for all of them:

    actions = policy.act(observations)
    observations, rewards, terms, truncs, infos = env.step(actions)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from policies.env.decision import DecisionState


@runtime_checkable
class Policy(Protocol):
    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, int]:
        """One action per agent for the current synchronisation cycle."""
        ...


class DecisionSource(Protocol):
    """Where a policy that reads the exact state finds the current decision: `SwarmEnv`."""

    @property
    def decision(self) -> DecisionState: ...


class AgentDecisionSource(DecisionSource, Protocol):
    """A `DecisionSource` that also names the agents it asks for actions (`SwarmEnv`)."""

    @property
    def possible_agents(self) -> Sequence[str]: ...
