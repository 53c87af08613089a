"""The conditional diffusion model whose reverse process is GDM-MADDPG's actor (Eqs. 27-31).

Schedule: the variance-preserving (VP) beta schedule of a discretised VP-SDE, as Diffusion-QL
(Wang et al., 2023) uses for few steps:
    alpha_t = exp(-beta_min / T - (beta_max - beta_min) (2t - 1) / (2 T^2)), beta_t = 1 - alpha_t.
Its product alpha_bar_T = exp(-(beta_min + beta_max) / 2) does not depend on T, so x_T is
(almost) pure noise whether T is 1 or 10; the linear DDPM schedule (1e-4 .. 0.02) is designed for
T ~ 1000 and leaves x_T mostly signal when T = 5.

Reverse step (Eqs. 27 and 30, with Sigma = beta_t I as the paper fixes it):
    x_{t-1} = (x_t - beta_t / sqrt(1 - alpha_bar_t) * eps_theta(x_t, g, t)) / sqrt(alpha_t)
              + sqrt(beta_t) * z,   z ~ N(0, I), and z = 0 on the last step (t = 1).
The condition g is the agent's observation (Eq. 32). Everything is differentiable, so the critic's
gradient reaches eps_theta through all T steps. x_0 is not clipped: it is a vector of action
scores (logits), not a bounded continuous action as in Diffusion-QL, and clipping would zero the
gradient of every clipped entry.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import torch
from torch import Tensor, nn
from torch.nn import functional as F


@dataclass(frozen=True)
class Schedule:
    """beta_t, alpha_t = 1 - beta_t and alpha_bar_t = prod_{s <= t} alpha_s for t = 1..T.

    Index k of each tensor holds step t = k + 1.
    """

    betas: Tensor
    alphas: Tensor
    alpha_bars: Tensor

    @property
    def steps(self) -> int:
        return int(self.betas.shape[0])


def vp_schedule(steps: int, beta_min: float = 0.1, beta_max: float = 10.0) -> Schedule:
    """The variance-preserving schedule described in the module docstring."""
    if steps < 1:
        raise ValueError(f"diffusion steps must be >= 1, got {steps}")
    t = torch.arange(1, steps + 1, dtype=torch.float64)
    alphas = torch.exp(-beta_min / steps - 0.5 * (beta_max - beta_min) * (2 * t - 1) / steps**2)
    betas = 1.0 - alphas
    return Schedule(betas=betas.float(), alphas=alphas.float(),
                    alpha_bars=torch.cumprod(alphas, 0).float())


def _linears(seq: nn.Sequential) -> list[nn.Linear]:
    """The Linear layers of `seq`, in order, typed as such (its items are typed Module)."""
    return [m for m in seq if isinstance(m, nn.Linear)]


def timestep_embedding(t: Tensor, dim: int) -> Tensor:
    """Sinusoidal embedding of the step t (Vaswani et al.), shape (len(t), dim)."""
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=torch.float32) / half)
    angles = t.float()[:, None] * freqs[None, :]
    return torch.cat([angles.sin(), angles.cos()], dim=1)


class EpsilonNet(nn.Module):
    """eps_theta(x_t, g, t): predicts the noise in x_t given the observation g and the step t.

    Hidden layers follow the paper's actor (256, 256, action dim); the step enters through a
    sinusoidal embedding passed through a small MLP, as in DDPM. SiLU, not Diffusion-QL's
    Mish: the two curves differ by < 0.05 everywhere, and Mish is far costlier on the CPU
    (docs/learning.md, "Choices, and why").

    The first layer acts on [x_t, g, emb(t)], so it splits into three products. `condition`
    computes g's share once per chain and `step_share` t's share once per step of the chain;
    `predict` adds x_t's share: the same function, with the widest product done once instead
    of T times.
    """

    def __init__(self, obs_dim: int, action_dim: int, hidden: int = 256, t_dim: int = 16):
        super().__init__()
        self.t_dim, self.action_dim = t_dim, action_dim
        self.t_mlp = nn.Sequential(nn.Linear(t_dim, 2 * t_dim), nn.SiLU(),
                                   nn.Linear(2 * t_dim, t_dim))
        self.net = nn.Sequential(
            nn.Linear(action_dim + obs_dim + t_dim, hidden), nn.SiLU(),
            nn.Linear(hidden, hidden), nn.SiLU(),
            nn.Linear(hidden, action_dim),
        )

    def condition(self, obs: Tensor) -> Tensor:
        """g's share of the first layer, bias included: (B, hidden)."""
        return F.linear(obs, *self.condition_weights())

    def condition_weights(self) -> tuple[Tensor, Tensor]:
        """The first layer's weight on g (a view) and its bias."""
        first = _linears(self.net)[0]
        return first.weight[:, self.action_dim:first.in_features - self.t_dim], first.bias

    def step_share(self, t: Tensor) -> Tensor:
        """emb(t)'s share of the first layer, emb = MLP(sinusoidal(t)): (len(t), hidden)."""
        first = _linears(self.net)[0]
        emb = self.t_mlp(timestep_embedding(t, self.t_dim).to(first.weight.dtype))
        return F.linear(emb, first.weight[:, -self.t_dim:])

    def forward(self, x_t: Tensor, cond: Tensor, t: Tensor) -> Tensor:
        """eps_theta from x_t, `condition(g)` and the steps t (one per row)."""
        return self.predict(x_t, cond, self.step_share(t), self.layers())

    def layers(self) -> tuple[Tensor, ...]:
        """The weights `predict` multiplies by: x_t's share of the first layer, then the
        second and last layers' weights and biases (views, so they follow every update)."""
        first, hidden, out = _linears(self.net)
        return (first.weight[:, : self.action_dim], hidden.weight, hidden.bias, out.weight,
                out.bias)

    def chain_tensors(self) -> tuple[Tensor, ...]:
        """Every tensor `step_share`, `layers` and `condition` read: what a cached chain
        depends on. Listed rather than walked with `parameters()`, which is slow enough to
        show in a decision's time."""
        t_in, t_out = _linears(self.t_mlp)
        first, hidden, out = _linears(self.net)
        return (t_in.weight, t_in.bias, t_out.weight, t_out.bias, first.weight, first.bias,
                hidden.weight, hidden.bias, out.weight, out.bias)

    def predict(self, x_t: Tensor, cond: Tensor, share: Tensor, layers: tuple[Tensor, ...]
                ) -> Tensor:
        """eps_theta from x_t, `condition(g)`, the steps' `step_share` and `layers()`.

        Functional calls on the layers' own weights: the same arithmetic as calling the
        modules, without their dispatch."""
        x_share, hidden_w, hidden_b, out_w, out_b = layers
        h = cond + F.linear(x_t, x_share) + share
        h = F.silu(F.linear(F.silu(h), hidden_w, hidden_b))
        return F.linear(h, out_w, out_b)


@dataclass(frozen=True)
class _Chain:
    key: tuple[tuple[int, int], ...]
    layers: tuple[Tensor, ...]
    shares: Tensor
    """(T, 1, hidden): `shares[k]` is step k + 1's `step_share`."""
    eps_coef: list[float]
    root_alpha: list[float]
    sigma: list[float]
    condition: tuple[Tensor, Tensor]
    """The first layer's weight on g and its bias, as `EpsilonNet.condition` reads them."""

    @functools.cached_property
    def folded(self) -> _Folded:
        """The weights `Diffusion._noise_free` multiplies by, derived once per chain."""
        x_share, hidden_w, hidden_b, out_w, out_b = self.layers
        cond_w, cond_b = self.condition
        return _Folded(
            cond_w.t().contiguous(), cond_b + self.shares, x_share.t().contiguous(),
            hidden_w.t().contiguous(), hidden_b,
            [((-c / r) * out_b, ((-c / r) * out_w).t().contiguous(), 1.0 / r)
             for c, r in zip(self.eps_coef, self.root_alpha, strict=True)])


@dataclass(frozen=True)
class _Folded:
    """The noise-free chain's weights, each transposed into a contiguous copy for
    `torch.addmm` (the views `F.linear` takes are slower to multiply by at a handful of
    rows), with the reverse step folded into the last layer: x_{t-1} = x_t / sqrt(alpha_t) +
    h W_t^T + b_t, where (W_t, b_t) is the last layer times -beta_t / (sqrt(1 - alpha_bar_t)
    sqrt(alpha_t)) (Eq. 27's mean, Eq. 30, without z)."""

    cond_t: Tensor
    """(obs_dim, hidden): the first layer's weight on g, transposed."""
    step_bias: Tensor
    """(T, 1, hidden): the first layer's bias plus each step's `step_share`."""
    x_t: Tensor
    hidden_t: Tensor
    hidden_b: Tensor
    out: list[tuple[Tensor, Tensor, float]]
    """Per step: (b_t, W_t^T, 1 / sqrt(alpha_t))."""


class Diffusion(nn.Module):
    """A conditional DDPM over R^action_dim: reverse sampling (Eqs. 27-30) and Eq. 31's loss."""

    betas: Tensor
    alphas: Tensor
    alpha_bars: Tensor

    def __init__(self, obs_dim: int, action_dim: int, steps: int = 5, hidden: int = 256):
        super().__init__()
        self.action_dim = action_dim
        self.eps_net = EpsilonNet(obs_dim, action_dim, hidden)
        schedule = vp_schedule(steps)
        self.register_buffer("betas", schedule.betas)
        self.register_buffer("alphas", schedule.alphas)
        self.register_buffer("alpha_bars", schedule.alpha_bars)
        self._cached: _Chain | None = None

    @property
    def steps(self) -> int:
        return int(self.betas.shape[0])

    def sample(self, obs: Tensor, x_T: Tensor | None = None, stochastic: bool = True) -> Tensor:
        """x_0 from x_T ~ N(0, I) in T reverse steps, conditioned on `obs` (B, obs_dim).

        `stochastic=False` without an `x_T` runs the noise-free chain: x_T = 0 (the prior's
        mean) and no z, so one observation always gives the same x_0 (`_noise_free`)."""
        if x_T is None and not stochastic:
            return self._noise_free(obs)
        x = torch.randn(obs.shape[0], self.action_dim) if x_T is None else x_T
        cond = self.eps_net.condition(obs)
        chain = self._chain()
        for k in reversed(range(self.steps)):
            eps = self.eps_net.predict(x, cond, chain.shares[k], chain.layers)
            x = (x - chain.eps_coef[k] * eps) / chain.root_alpha[k]
            if k > 0 and stochastic:
                x = x + chain.sigma[k] * torch.randn_like(x)
        return x

    def _noise_free(self, obs: Tensor) -> Tensor:
        """The chain from x_T = 0 without z, in fewer and faster tensor operations
        (`_Folded`): the product of x_T = 0 is skipped, the additions are fused into the
        products, and every product is by a contiguous copy of its weight. On the CPU a
        decision's chain is a few dozen operations on a handful of rows, so their count and
        their launch cost are its cost: 30 operations instead of 48 at T = 5 (timings in
        docs/learning.md). The same function as `sample` from an explicit zero x_T up to
        float32 rounding (the sums run in another order); used by decisions only, never in
        training."""
        fold = self._chain().folded
        conds = torch.mm(obs, fold.cond_t) + fold.step_bias  # every step's in one operation
        x: Tensor | None = None
        for k in reversed(range(self.steps)):
            h = conds[k]
            if x is not None:
                h = torch.addmm(h, x, fold.x_t)
            h = F.silu(torch.addmm(fold.hidden_b, F.silu(h, inplace=True), fold.hidden_t),
                       inplace=True)
            out_b, out_t, inv_root_alpha = fold.out[k]
            step = torch.addmm(out_b, h, out_t)
            x = step if x is None else step.add_(x, alpha=inv_root_alpha)
        assert x is not None, "a schedule has at least one step"
        return x

    def _chain(self) -> _Chain:
        """What every chain shares: each step's `step_share` and coefficients.

        Kept between calls only where nothing can change it, out of training and without
        autograd (a decision): the key holds each input tensor's version counter, which every
        in-place write bumps (an optimiser step, `load_state_dict`), so a cached chain is never
        stale. A decision's chain then runs T predictions and nothing else. The layers' weight
        views are kept too, and `_noise_free`'s folded last layers are derived from them
        once."""
        tensors = (*self.eps_net.chain_tensors(), self.betas, self.alphas, self.alpha_bars)
        key = tuple((x.data_ptr(), x._version) for x in tensors)
        cacheable = not (self.training or torch.is_grad_enabled())
        if cacheable and self._cached is not None and self._cached.key == key:
            return self._cached
        shares = self.eps_net.step_share(torch.arange(1, self.steps + 1))  # all T at once
        chain = _Chain(
            key,
            self.eps_net.layers(),
            shares[:, None, :],
            # Python floats: the same float32 values as per-step tensor arithmetic, without
            # a dozen tiny tensor ops per step.
            (self.betas / torch.sqrt(1.0 - self.alpha_bars)).tolist(),
            torch.sqrt(self.alphas).tolist(),
            torch.sqrt(self.betas).tolist(),
            self.eps_net.condition_weights(),
        )
        self._cached = chain if cacheable else None
        return chain

    def denoising_loss(self, x_0: Tensor, obs: Tensor) -> Tensor:
        """Eq. 31: E ||eps - eps_theta(sqrt(abar_t) x_0 + sqrt(1 - abar_t) eps, g, t)||^2."""
        batch = x_0.shape[0]
        k = torch.randint(0, self.steps, (batch,))
        eps = torch.randn_like(x_0)
        alpha_bar = self.alpha_bars[k][:, None]
        x_t = torch.sqrt(alpha_bar) * x_0 + torch.sqrt(1.0 - alpha_bar) * eps
        return ((eps - self.eps_net(x_t, self.eps_net.condition(obs), k + 1)) ** 2).mean()
