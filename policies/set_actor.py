"""A split policy for any swarm: the pipeline decoder's moves scored one by one by a shared
network, so nothing in it is sized by N or by the DNN's number of blocks.

At every step of `pipeline.decode` the holder of the data chooses one move (b, v): end its
stage at cut b and hand the tensor to v (v = the leader: send the result home). Each open
move becomes one token of `ENTRY_FEATURES` numbers: what the system model says of it (the
stage's value, the exact U if it ends the pipeline, the look-ahead's two estimates of the U
it can lead to, each also relative to the step's best, whether v could finish alone or in two
stages from b and how far it could get), where the pipeline stands (cut, prefix values,
followers left, the swarm's size) and what v is (its speed, energy and link from the holder,
each relative to the swarm). One network scores every token with the same weights, so the
policy is equivariant to the order of the followers and runs at any N and L; the move is the
arg-max over the step's tokens.

The scorer is either an MLP or, as the paper's GDM actor, a conditional DDPM whose x_0 is the
token's score: T reverse steps (Eqs. 27-30) from x_T = 0 at decision time, conditioned on
the token. Training is in `policies.set_train`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from policies.checkpoint import POLICY_META, POLICY_WEIGHTS
from policies.env.assignment import LEADER, Assignment
from policies.env.decision import DecisionState
from policies.pipeline import (
    VALUE_SCALE,
    LookAhead,
    Move,
    Moves,
    Step,
    estimate_totals,
    moves,
    walk,
)
from policies.policy import AgentDecisionSource
from policies.set_numpy import numpy_forward

ENTRY_FEATURES = 22
KIND = "set-actor"
"""`policy.json`'s `kind` for these checkpoints (the fixed-size ones have none)."""
ARCHITECTURE = 2
"""`policy.json`'s `architecture` of a set actor: 2 reads the step's other moves through a
pooled context; 1 (the first round's) scored each token alone and no longer loads."""


@dataclass(frozen=True)
class StepTokens:
    """The open moves of one step: their tokens and where each sits in the (b, v) grid."""

    tokens: np.ndarray
    """(K, ENTRY_FEATURES) float32."""
    cut: np.ndarray
    """(K,) b of each move."""
    nxt: np.ndarray
    """(K,) v of each move."""
    grid: Moves


def step_tokens(state: DecisionState, step: Step, ahead: LookAhead, const: np.ndarray,
                keep: int | None = None, keep_by: int = 0) -> StepTokens:
    """The tokens of every move open at `step` (none when the holder has no move), or with
    `keep` only of those `kept_tokens` would keep by estimate `keep_by`: the rest are never
    built, and what each kept token says relative to the step's best is relative to all its
    moves, as without."""
    n, n_blocks = state.n_uavs, state.n_blocks
    grid = moves(state, step, ahead, const)
    cut, nxt = np.nonzero(grid.mask)
    if len(cut) == 0:
        return StepTokens(np.empty((0, ENTRY_FEATURES), np.float32), cut, nxt, grid)
    est = estimate_totals(step, ahead, grid, const)[:, nxt, cut] / VALUE_SCALE  # (2, K)
    below_best = est - est.max(axis=1, keepdims=True)
    if keep is not None and len(cut) > keep:
        kept = _kept(below_best[keep_by], keep)
        cut, nxt, est, below_best = cut[kept], nxt[kept], est[:, kept], below_best[:, kept]
    n_cuts = n_blocks + 1
    home = nxt == LEADER
    rate = state.rate_bps[step.holder, nxt]
    rate = np.where(home | (nxt == step.holder), 0.0, rate)
    top_rate = max(float(np.max(rate)), 1.0)
    free = n - 1 - len(step.used) - (step.holder != LEADER)
    out = np.empty((len(cut), ENTRY_FEATURES), np.float32)
    out[:, 0] = grid.value[cut, nxt] / VALUE_SCALE
    out[:, 1] = np.where(home, grid.end_total[cut] / VALUE_SCALE, 0.0)
    out[:, 2:4] = est.T
    out[:, 4:6] = below_best.T
    out[:, 6:10] = ahead.rows.reshape(n, 4, n_cuts)[nxt, :, cut]
    out[:, 10] = home
    out[:, 11] = cut / n_blocks
    out[:, 12] = (cut - step.start) / n_blocks
    out[:, 13:18] = (step.start / n_blocks, step.prefix[0] / VALUE_SCALE,
                     step.prefix[1] / VALUE_SCALE, free / max(n - 1, 1), math.log2(n) / 6.0)
    out[:, 18] = state.compute_hz[nxt] / state.compute_hz.max()
    out[:, 19] = state.energy_left_j[nxt] / state.battery_j[nxt]
    out[:, 20] = rate / top_rate
    out[:, 21] = len(step.used) / max(n - 1, 1)
    return StepTokens(out, cut, nxt, grid)


TokenScorer = Callable[[np.ndarray], np.ndarray]
"""(K, ENTRY_FEATURES) tokens -> (K,) scores."""


def decode_tokens(state: DecisionState, score: TokenScorer, keep: int | None = None,
                  keep_by: int = 0) -> Assignment:
    """`pipeline.walk` with each move the best-scoring token of its step (of the `keep`
    most promising by estimate `keep_by`, as `kept_tokens` picks them, when given)."""

    def choose(step: Step, ahead: LookAhead, const: np.ndarray) -> Move | None:
        at = step_tokens(state, step, ahead, const, keep, keep_by)
        if len(at.cut) == 0:
            return None
        k = int(np.argmax(score(at.tokens)))
        end, nxt = int(at.cut[k]), int(at.nxt[k])
        return end, nxt, at.grid.both[:, end, nxt]

    return walk(state, choose)


@dataclass(frozen=True)
class SetConfig:
    actor: str = "diffusion"
    """'diffusion' (the GDM actor) or 'mlp'."""
    hidden: int = 64
    diffusion_steps: int = 5
    prior_estimate: int = 0
    """Which look-ahead estimate the score starts from (`PRIOR_COLUMN` + this): 0, v runs one
    stage and sends the result home; 1, the relaxed chain that `decoder-only` arg-maxes."""


PRIOR_COLUMN = 4
"""The token column the score starts from by default: the look-ahead's estimate 0 of the U a
move can lead to (v runs one stage of its choice from b and sends the result home), less the
step's best (0 for the best move, negative for the others). Estimate 1's is the next."""
PRIOR_WEIGHT = 5.0
"""Its initial weight (learned): the estimate's own ranking, as a confident softmax."""


class _Scorer(nn.Module):
    """score = w * the system model's estimate (`PRIOR_COLUMN`) + a learned correction that
    starts at zero, so the untrained scorer is the arg-max of that estimate and what
    training adds is the correction.

    The correction sees each move in the context of the step's others: every token is
    encoded alone (phi), and the encodings' max and mean over the step's moves are set
    beside each one's own. Pooling keeps the scorer equivariant to the moves' (and so the
    followers') order and its cost linear in their number; the context is what a move's
    worth relative to the rest is read from (docs/learning.md, second round). `valid` marks
    the real tokens of zero-padded batches."""

    def __init__(self, hidden: int, prior_estimate: int) -> None:
        super().__init__()
        if prior_estimate not in (0, 1):
            raise ValueError(f"prior_estimate {prior_estimate}: the look-ahead has 0 and 1")
        self.prior_column = PRIOR_COLUMN + prior_estimate
        self.prior_weight = nn.Parameter(torch.tensor(PRIOR_WEIGHT))
        self.phi = nn.Sequential(nn.Linear(ENTRY_FEATURES, hidden), nn.SiLU(),
                                 nn.Linear(hidden, hidden), nn.SiLU())

    def prior(self, tokens: Tensor) -> Tensor:
        return self.prior_weight * tokens[..., self.prior_column]

    def pooled(self, layer: nn.Linear, tokens: Tensor, valid: Tensor | None) -> Tensor:
        """`layer` (3 hidden -> out) applied to each token's context: its encoding, then the
        step's max and mean. The pooled two thirds of the product are one vector per step,
        so they are multiplied once and broadcast, not once per token (the same sum)."""
        h = self.phi(tokens)
        if valid is None:
            top, mean = h.max(-2, keepdim=True).values, h.mean(-2, keepdim=True)
        else:
            m = valid[..., None]
            top = torch.where(m, h, -torch.inf).max(-2, keepdim=True).values
            mean = (h * m).sum(-2, keepdim=True) / m.sum(-2, keepdim=True).clamp(min=1)
        width = h.shape[-1]
        w = layer.weight
        step = F.linear(top, w[:, width:2 * width]) + F.linear(mean, w[:, 2 * width:])
        return F.linear(h, w[:, :width], layer.bias) + step


def _linear(module: nn.Module) -> nn.Linear:
    """A Sequential's item as the nn.Linear it was built as (indexing is typed Module)."""
    assert isinstance(module, nn.Linear)
    return module


def _start_at_zero(layer: nn.Linear) -> None:
    """A last layer of zeros: the untrained correction is 0, the scorer the prior alone."""
    nn.init.zeros_(layer.weight)
    nn.init.zeros_(layer.bias)


class TokenMLP(_Scorer):
    """A token's score: the prior plus 3 hidden (its context) -> hidden -> 1, SiLU."""

    def __init__(self, hidden: int, prior_estimate: int = 0) -> None:
        super().__init__(hidden, prior_estimate)
        self.net = nn.Sequential(nn.Linear(3 * hidden, hidden), nn.SiLU(), nn.Linear(hidden, 1))
        _start_at_zero(_linear(self.net[-1]))

    def forward(self, tokens: Tensor, valid: Tensor | None = None) -> Tensor:
        first, act, out = self.net
        return self.prior(tokens) + out(act(self.pooled(_linear(first), tokens, valid))
                                        ).squeeze(-1)


class TokenDiffusion(_Scorer):
    """A conditional DDPM over one token's score correction: eps_theta(x_t, token, t), the VP
    schedule of `policies.diffusion`, and its reverse chain from x_T = 0 (Eq. 27's mean,
    Eq. 30, without z) as the correction added to the prior. The token's share of the first
    layer is computed once per chain, not once per step."""

    betas: Tensor
    alphas: Tensor
    alpha_bars: Tensor

    def __init__(self, hidden: int, steps: int, prior_estimate: int = 0) -> None:
        super().__init__(hidden, prior_estimate)
        from policies.diffusion import vp_schedule

        schedule = vp_schedule(steps)
        self.register_buffer("betas", schedule.betas)
        self.register_buffer("alphas", schedule.alphas)
        self.register_buffer("alpha_bars", schedule.alpha_bars)
        self.cond = nn.Linear(3 * hidden, hidden)
        self.x_in = nn.Linear(1, hidden, bias=False)
        self.t_emb = nn.Embedding(steps, hidden)
        self.body = nn.Sequential(nn.SiLU(), nn.Linear(hidden, hidden), nn.SiLU(),
                                  nn.Linear(hidden, 1))
        _start_at_zero(_linear(self.body[-1]))

    @property
    def steps(self) -> int:
        return int(self.betas.shape[0])

    def _eps(self, h: Tensor) -> Tensor:
        """eps_theta from the first layer's output h = cond(token) + x_t's share + t's."""
        hidden, out = _linear(self.body[1]), _linear(self.body[3])
        h = F.silu(F.linear(F.silu(h), hidden.weight, hidden.bias))
        return F.linear(h, out.weight, out.bias).squeeze(-1)

    def forward(self, tokens: Tensor, valid: Tensor | None = None) -> Tensor:
        """The prior plus x_0 of the noise-free reverse chain: each token's score. x_T = 0,
        so the first step's x_t share is skipped; functional calls, since a decision scores
        a few hundred tokens and the modules' dispatch would cost more than their products."""
        cond = self.pooled(self.cond, tokens, valid)
        x_weight = self.x_in.weight[:, 0]
        coef = (self.betas / torch.sqrt(1.0 - self.alpha_bars)).tolist()
        root = torch.sqrt(self.alphas).tolist()
        x: Tensor | None = None
        for k in reversed(range(self.steps)):
            h = cond + self.t_emb.weight[k]
            if x is not None:
                h = torch.addcmul(h, x[..., None], x_weight)
            eps = self._eps(h)
            x = (-coef[k] / root[k]) * eps if x is None else (x - coef[k] * eps) / root[k]
        assert x is not None, "a schedule has at least one step"
        return self.prior(tokens) + x

    def denoising_loss(self, x_0: Tensor, tokens: Tensor, valid: Tensor) -> Tensor:
        """Eq. 31 on every `valid` token: x_0 = +1 for the teacher's move, -1 for the
        others."""
        k = torch.randint(0, self.steps, x_0.shape)
        noise = torch.randn_like(x_0)
        abar = self.alpha_bars[k]
        x_t = torch.sqrt(abar) * x_0 + torch.sqrt(1.0 - abar) * noise
        h = self.pooled(self.cond, tokens, valid) + self.x_in(x_t[..., None]) + self.t_emb(k)
        return ((noise - self._eps(h)) ** 2)[valid].mean()


def make_scorer(config: SetConfig) -> nn.Module:
    if config.actor == "mlp":
        return TokenMLP(config.hidden, config.prior_estimate)
    if config.actor == "diffusion":
        return TokenDiffusion(config.hidden, config.diffusion_steps, config.prior_estimate)
    raise ValueError(f"unknown set actor {config.actor!r}: 'diffusion' or 'mlp'")


TOKENS_SCORED = 128
"""At most about this many of a step's moves go through the scorer at decision time: those the
look-ahead's estimate 0 (`PRIOR_COLUMN`) ranks highest; the rest score -inf. A large swarm's
first step has up to L x N open moves (650 at N = 32 on YOLOv5s), and the scorer's cost grows
with them, while the move it picks was, on the tuning states, always among the estimate's best
128 (docs/learning.md: same utility on 40 tuning states at N = 32 and 20 at N = 64)."""


def kept_tokens(tokens: np.ndarray, keep: int, column: int = PRIOR_COLUMN) -> np.ndarray:
    """Indices of the tokens whose estimate (`column`) reaches the `keep`-th highest, ties all
    kept, so which moves survive does not depend on the followers' order."""
    return _kept(tokens[:, column], keep)


def _kept(key: np.ndarray, keep: int) -> np.ndarray:
    if len(key) <= keep:
        return np.arange(len(key))
    return np.nonzero(key >= np.partition(key, -keep)[-keep])[0]


class SetPolicy:
    """A `Policy` for any swarm: decides `env.decision` with `decode_tokens` and the scorer,
    which scores only the `keep` most promising moves of each step (`kept_tokens`)."""

    def __init__(self, scorer: nn.Module, env: AgentDecisionSource | None = None, name: str = "set",
                 keep: int = TOKENS_SCORED,
                 forward: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        self.scorer = scorer.eval()
        self.env = env
        self.name = name
        self.keep = keep
        self.forward = numpy_forward(self.scorer) if forward is None else forward
        """`scorer`'s weights as they were here, run in numpy (`policies.set_numpy`)."""
        self.keep_by = getattr(scorer, "prior_column", PRIOR_COLUMN) - PRIOR_COLUMN
        """The moves kept are the best by the estimate the scorer's prior reads."""

    def score(self, tokens: np.ndarray) -> np.ndarray:
        kept = kept_tokens(tokens, self.keep, PRIOR_COLUMN + self.keep_by)
        if len(kept) == len(tokens):
            return self.forward(tokens)
        scores = np.full(len(tokens), -np.inf, np.float32)
        scores[kept] = self.forward(tokens[kept])
        return scores

    def choose(self, state: DecisionState) -> Assignment:
        """`decode_tokens` builds only the kept moves' tokens, so they go to the scorer as
        they are (`score` would select the same ones again)."""
        return decode_tokens(state, self.forward, self.keep, self.keep_by)

    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, int]:
        if self.env is None:
            raise ValueError("a set policy decides on its env's decision state: bind one first")
        state = self.env.decision
        actions = self.choose(state).to_actions(state.n_uavs)
        return {a: actions[i] for i, a in enumerate(self.env.possible_agents)
                if a in observations}

    def bound(self, env: AgentDecisionSource) -> SetPolicy:
        """The same weights deciding on `env` (what `swarmctl eval` builds per state)."""
        return SetPolicy(self.scorer, env, self.name, self.keep, self.forward)


def save_set_policy(directory: Path, scorer: nn.Module, config: SetConfig, algo: str,
                    made_by: str, extra: dict[str, Any] | None = None) -> None:
    from safetensors.torch import save_file

    directory.mkdir(parents=True, exist_ok=True)
    save_file({k: v.contiguous() for k, v in scorer.state_dict().items()},
              directory / POLICY_WEIGHTS)
    meta = {"kind": KIND, "algo": algo, "config": asdict(config), "made_by": made_by,
            "features": ENTRY_FEATURES, "architecture": ARCHITECTURE, **(extra or {})}
    (directory / POLICY_META).write_text(json.dumps(meta, indent=1) + "\n")


def _set_meta(directory: Path) -> dict[str, Any] | None:
    """The `policy.json` of a set policy in `directory`, or None if it holds none."""
    try:
        meta = json.loads((directory / POLICY_META).read_text())
    except (OSError, ValueError):
        return None
    return meta if isinstance(meta, dict) and meta.get("kind") == KIND else None


def is_set_policy(directory: Path) -> bool:
    return _set_meta(directory) is not None


def set_policy_exact_up_to(directory: Path) -> int | None:
    """The largest N whose states the set policy in `directory` learnt from the exact
    oracle (its teacher's `oracle_max_uavs`), or None if `directory` holds no set policy."""
    meta = _set_meta(directory)
    if meta is None:
        return None
    teacher = meta.get("teacher") or {}  # None: learnt by reward alone
    sizes = [n for n in teacher.get("sizes", []) if n <= teacher.get("oracle_max_uavs", 0)]
    return max(sizes, default=None)


SET_SHAPES = ((ENTRY_FEATURES,), (1,))
"""A set policy's interface on the bus: one token in, one score out, whatever the swarm."""


def set_architecture(actor: str) -> str:
    """The name a set policy's scorer goes by in a policy message: `set-diffusion`,
    `set-mlp` (apart from the fixed-size actors' `diffusion` and `mlp`)."""
    return f"set-{actor}"


def set_policy_from(meta: dict[str, Any], tensors: dict[str, Tensor], where: str,
                    env: AgentDecisionSource | None = None) -> SetPolicy:
    """The set policy a `policy.json` (`meta`) and its weights describe, checked first."""
    if meta.get("kind") != KIND or meta.get("features") != ENTRY_FEATURES:
        raise ValueError(f"{where}: not a set-actor policy of {ENTRY_FEATURES} features")
    if meta.get("architecture", 1) != ARCHITECTURE:
        raise ValueError(f"{where}: set-actor architecture {meta.get('architecture', 1)}, "
                         f"this build runs {ARCHITECTURE} (pooled context); train it again "
                         f"with swarmctl train-set")
    scorer = make_scorer(SetConfig(**meta["config"]))
    scorer.load_state_dict(tensors)
    return SetPolicy(scorer, env, name=meta["algo"])


def set_policy_meta(directory: Path) -> dict[str, Any]:
    meta = _set_meta(directory)
    if meta is None:
        raise ValueError(f"{directory}: not a set-actor policy")
    return meta


def load_set_policy(directory: Path) -> SetPolicy:
    from safetensors.torch import load_file

    return set_policy_from(set_policy_meta(directory), load_file(directory / POLICY_WEIGHTS),
                           str(directory))
