"""Actors behind one interface: observation in, one score per discrete action out.

Both actors map an observation batch (B, obs_dim) to scores (B, n_actions); the action taken is
the arg-max of softmax(x_0), a_t = f(x_0) of Algorithm 2. The softmax is what training uses:
the critic scores every discrete choice of an agent at once (`policies.maddpg.CentralCritic`), so
the actor's objective E_{a ~ softmax(x_0)} Q(a) is differentiable in x_0 and -Q flows back
through the whole reverse chain, with no relaxation of the discrete action (Gumbel or
straight-through) needed.
"""

from __future__ import annotations

from typing import Literal

from torch import Tensor, nn

from policies.diffusion import Diffusion

ActorKind = Literal["diffusion", "mlp"]


class MLPActor(nn.Module):
    """MADDPG's actor of Section 7.1: hidden layers 256, 256, then the action dimension."""

    def __init__(self, obs_dim: int, n_actions: int, hidden: int = 256):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(obs_dim, hidden), nn.ReLU(),
            nn.Linear(hidden, hidden), nn.ReLU(),
            nn.Linear(hidden, n_actions),
        )

    def forward(self, obs: Tensor) -> Tensor:
        return self.net(obs)


class DiffusionActor(nn.Module):
    """GDM-MADDPG's actor: the reverse denoising chain conditioned on the observation.

    In training mode the chain samples (x_T ~ N(0, I), noise at every step), which also
    explores. In eval mode (`ActorPolicy`: evaluation and the live swarm) it runs noise-free
    from the prior's mean, the deterministic counterpart, as one takes a Gaussian policy's mean
    rather than a sample when deploying it, and scores better so (docs/learning.md).
    """

    def __init__(self, obs_dim: int, n_actions: int, hidden: int = 256, steps: int = 5):
        super().__init__()
        self.diffusion = Diffusion(obs_dim, n_actions, steps=steps, hidden=hidden)

    def forward(self, obs: Tensor) -> Tensor:
        return self.diffusion.sample(obs, stochastic=self.training)


def make_actor(kind: ActorKind, obs_dim: int, n_actions: int, hidden: int = 256,
               steps: int = 5) -> nn.Module:
    if kind == "diffusion":
        return DiffusionActor(obs_dim, n_actions, hidden=hidden, steps=steps)
    if kind == "mlp":
        return MLPActor(obs_dim, n_actions, hidden=hidden)
    raise ValueError(f"unknown actor kind {kind!r}")
