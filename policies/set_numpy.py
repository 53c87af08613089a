"""The set scorers' forward pass in numpy, for decisions.

A decision scores a few dozen to 128 tokens per pipeline step through a network of five
small products. Through torch, each operator's dispatch costs more than its arithmetic; the
same products in numpy cost a fraction of that (docs/learning.md, "Fifth round"). Training
and the bus keep the torch modules; this module reads their weights once and runs the same
equations on float32 arrays. `tests/test_set_actor.py` holds it to the torch forward pass.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn

if TYPE_CHECKING:  # set_actor imports this module
    from policies.set_actor import TokenDiffusion, TokenMLP

Array = np.ndarray


def _silu(x: Array) -> Array:
    with np.errstate(over="ignore"):
        return x / (1.0 + np.exp(-x))


def _weights(module: nn.Module) -> dict[str, Array]:
    return {name: p.detach().numpy().copy() for name, p in module.state_dict().items()}


class _NumpyScorer:
    """The shared part of both scorers: the prior and the pooled first layer."""

    def __init__(self, module: TokenMLP | TokenDiffusion, pooled_layer: str) -> None:
        w = _weights(module)
        self.prior_weight = np.float32(w["prior_weight"])
        self.phi = (w["phi.0.weight"].T, w["phi.0.bias"], w["phi.2.weight"].T, w["phi.2.bias"])
        width = self.phi[2].shape[1]
        layer = w[f"{pooled_layer}.weight"]
        self.own, self.top, self.mean = (layer[:, k * width:(k + 1) * width].T for k in range(3))
        self.bias = w[f"{pooled_layer}.bias"]
        self.w = w
        self.prior_column = module.prior_column

    def pooled(self, tokens: Array) -> Array:
        w1, b1, w2, b2 = self.phi
        h = _silu(_silu(tokens @ w1 + b1) @ w2 + b2)
        step = h.max(axis=0) @ self.top + h.mean(axis=0) @ self.mean
        return h @ self.own + (self.bias + step)

    def prior(self, tokens: Array) -> Array:
        return self.prior_weight * tokens[:, self.prior_column]


class _NumpyMLP(_NumpyScorer):
    def __init__(self, module: TokenMLP) -> None:
        super().__init__(module, "net.0")
        self.out = (self.w["net.2.weight"][0], self.w["net.2.bias"][0])

    def __call__(self, tokens: Array) -> Array:
        out_w, out_b = self.out
        return self.prior(tokens) + (_silu(self.pooled(tokens)) @ out_w + out_b)


class _NumpyDiffusion(_NumpyScorer):
    def __init__(self, module: TokenDiffusion) -> None:
        super().__init__(module, "cond")
        w = self.w
        self.x_weight = w["x_in.weight"][:, 0]
        self.t_emb = w["t_emb.weight"]
        self.hidden = (w["body.1.weight"].T, w["body.1.bias"])
        self.out = (w["body.3.weight"][0], w["body.3.bias"][0])
        betas, alphas, alpha_bars = (w[k] for k in ("betas", "alphas", "alpha_bars"))
        self.coef = (betas / np.sqrt(np.float32(1.0) - alpha_bars)).tolist()
        self.root = np.sqrt(alphas).tolist()

    def __call__(self, tokens: Array) -> Array:
        """The noise-free reverse chain from x_T = 0, as `TokenDiffusion.forward`."""
        cond = self.pooled(tokens)
        hidden_w, hidden_b = self.hidden
        out_w, out_b = self.out
        x: Array | None = None
        for k in reversed(range(len(self.coef))):
            h = cond + self.t_emb[k]
            if x is not None:
                h = h + x[:, None] * self.x_weight
            eps = _silu(_silu(h) @ hidden_w + hidden_b) @ out_w + out_b
            coef, root = self.coef[k], self.root[k]
            x = (-coef / root) * eps if x is None else (x - coef * eps) / root
        assert x is not None, "a schedule has at least one step"
        return self.prior(tokens) + x


def numpy_forward(scorer: nn.Module) -> Callable[[Array], Array]:
    """(K, ENTRY_FEATURES) float32 tokens of one step -> (K,) scores, from `scorer`'s weights
    as they are now. A `TokenMLP` or `TokenDiffusion` runs in numpy; any other module (the
    tests' hand-built scorers) through torch."""
    from policies.set_actor import TokenDiffusion, TokenMLP

    if isinstance(scorer, TokenMLP):
        return _NumpyMLP(scorer)
    if isinstance(scorer, TokenDiffusion):
        return _NumpyDiffusion(scorer)

    def through_torch(tokens: Array) -> Array:
        with torch.no_grad():
            return scorer(torch.from_numpy(tokens)).numpy()

    return through_torch
