"""A trained actor deciding: the runtime policy, apart from the learner (`policies.maddpg`).

`ActorPolicy` wraps a trained actor as a `Policy`; `decide` turns its scores into the joint
action with either decoder (`independent`: every agent's arg-max; `pipeline`:
`policies.pipeline`, the agents deciding in the order the data reaches them);
`with_agent_ids` and `pipeline_inputs` build the actor's input rows, as training builds them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Literal

import numpy as np
import torch
from torch import Tensor, nn

from policies.env.decision import DecisionState
from policies.pipeline import decode
from policies.policy import DecisionSource

Decoder = Literal["independent", "pipeline"]


def with_agent_ids(obs: Tensor) -> Tensor:
    """Append a one-hot of each agent's index: (..., N, D) -> (..., N, D + N)."""
    n = obs.shape[-2]
    ids = torch.eye(n, dtype=obs.dtype).expand(*obs.shape[:-2], n, n)
    return torch.cat([obs, ids], dim=-1)


def pipeline_inputs(agents: Tensor, features: Tensor) -> Tensor:
    """Actor rows from (..., N, obs_dim + N) observations with their `with_agent_ids` and
    (..., N, context) step features. The first part is taken ready-made: a decision's steps
    share it."""
    return torch.cat([agents, features.to(agents.dtype)], dim=-1)


@torch.no_grad()
def decide(actor: nn.Module, decoder: Decoder, obs: np.ndarray,
           state: DecisionState | None) -> np.ndarray:
    """The joint action (N,) the actor picks without exploration."""
    obs_t = torch.as_tensor(obs)
    if decoder == "independent":
        return actor(with_agent_ids(obs_t)).argmax(dim=-1).numpy()
    if state is None:
        raise ValueError("the pipeline decoder needs the decision state (the stage terms)")

    agents = with_agent_ids(obs_t)

    def score(features: np.ndarray, mask: np.ndarray) -> np.ndarray:
        return actor(pipeline_inputs(agents, torch.from_numpy(features))).numpy()

    return np.array(decode(state, score).to_actions(len(obs)))


class ActorPolicy:
    """A trained actor as a `Policy`: `act(observations) -> actions`, greedy (no exploration).

    The pipeline decoder reads the decision state from `env.decision` at each call, as the
    exact-state baselines do; a policy built without `env` (a follower that only holds the
    swarm's policy) cannot decide with it."""

    def __init__(self, actor: nn.Module, agents: Sequence[str], decoder: Decoder = "independent",
                 env: DecisionSource | None = None):
        self.actor = actor.eval()
        self.agents = list(agents)
        self.decoder = decoder
        self.env = env

    def bound(self, env: DecisionSource) -> ActorPolicy:
        """The same actor deciding in `env`'s decisions."""
        return ActorPolicy(self.actor, self.agents, self.decoder, env)

    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, int]:
        obs = np.stack([np.asarray(observations[a], np.float32) for a in self.agents])
        state = self.env.decision if self.env is not None else None
        actions = decide(self.actor, self.decoder, obs, state)
        return {a: int(c) for a, c in zip(self.agents, actions.tolist(), strict=True)}
