"""Training the any-swarm policy (`policies.set_actor`) from a teacher, on a mix of swarm
sizes and DNNs.

The teacher is the exact oracle where its dynamic programme is cheap (N <= 12) and the
beam search, run to a fixed width, beyond it. Each training decision is a state of
the environment at a drawn N and model; the teacher's pipeline is walked step by step as the
decoder would build it, and every step gives the open moves' tokens and the teacher's move.
The scorer learns the teacher's move by cross-entropy over each step's moves (through the
whole reverse chain for the diffusion actor, plus Eq. 31's denoising loss on x_0 = +1 for the
teacher's move and -1 for the rest). States are drawn with seeds of their own
(`train_seed`), apart from the evaluation's (`policies.evaluate.state_seed`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch

from policies.env.assignment import LEADER, Assignment
from policies.env.decision import DecisionState, StageTable, stage_path
from policies.oracle import ORACLE_MAX_UAVS, solve
from policies.pipeline import Step, advance, lookahead, terminal_constants
from policies.search import beam_search
from policies.set_actor import ENTRY_FEATURES, SetConfig, TokenDiffusion, make_scorer, step_tokens
from policies.torch_state import torch_settings

if TYPE_CHECKING:
    from policies.env.swarm_env import SwarmEnv

MODELS = (("yolov5s", 640), ("yolov5s", 320), ("alexnet", 224), ("vgg16", 224))


def train_seed(seed: int, k: int) -> int:
    return 3 * 10**9 + seed * 10**6 + k


@dataclass(frozen=True)
class TeacherSpec:
    sizes: tuple[int, ...] = (2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 16, 24, 32)
    models: tuple[tuple[str, int], ...] = MODELS
    oracle_max_uavs: int = ORACLE_MAX_UAVS
    search_width: int = 32
    """The beam search's widest pass beyond `oracle_max_uavs`: a width, not a time budget,
    so that the labels (and a seeded training run) repeat whatever the machine's load."""


def teacher(state: DecisionState, spec: TeacherSpec) -> Assignment:
    if state.n_uavs <= spec.oracle_max_uavs:
        return solve(StageTable.build(state)).assignment
    return beam_search(state, math.inf, max_width=spec.search_width).assignment


def teacher_steps(state: DecisionState, assignment: Assignment
                  ) -> Iterator[tuple[np.ndarray, int]]:
    """(tokens, index of the teacher's move) for every step of `assignment`'s pipeline."""
    const = terminal_constants(state)
    ahead = lookahead(state, const)
    step = Step.first()
    path = stage_path(assignment) if assignment.uavs else [(LEADER, 0, 0, LEADER)]
    for _u, _a, b, v in path:
        at = step_tokens(state, step, ahead, const)
        hit = np.flatnonzero((at.cut == b) & (at.nxt == v))
        if hit.size != 1:
            raise AssertionError(f"the teacher's move ({b}, {v}) is not an open move")
        yield at.tokens, int(hit[0])
        if v != LEADER:
            step = advance(step, b, v, at.grid.both[:, b, v])


def collect(spec: TeacherSpec, decisions: int, seed: int,
            on_decision: Callable[[int], None] | None = None
            ) -> list[tuple[np.ndarray, int]]:
    """The teacher's steps on `decisions` states, each at a size and model drawn at
    random (seeded) from the spec's."""
    from policies.train import EnvSpec

    envs: dict[tuple[int, str, int], SwarmEnv] = {}
    steps: list[tuple[np.ndarray, int]] = []
    combos = [(n, m) for n in spec.sizes for m in spec.models]
    rng = np.random.default_rng(seed)
    for k in range(decisions):
        n, (model, size) = combos[int(rng.integers(len(combos)))]
        key = (n, model, size)
        if key not in envs:
            envs[key] = EnvSpec(n_uavs=n, model=model, input_size=size).make()
        env = envs[key]
        env.reset(seed=train_seed(seed, k))
        state = env.decision
        steps += list(teacher_steps(state, teacher(state, spec)))
        if on_decision is not None:
            on_decision(k)
    return steps


def padded(steps: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(tokens (B, K, F) zero-padded to the widest step, valid (B, K)): a batch of steps'
    tokens, as the scorers take them (`valid` keeps the padding out of the pooled context)."""
    width = max(len(t) for t in steps)
    tokens = np.zeros((len(steps), width, ENTRY_FEATURES), np.float32)
    valid = np.zeros((len(steps), width), bool)
    for row, t in enumerate(steps):
        tokens[row, :len(t)] = t
        valid[row, :len(t)] = True
    return tokens, valid


def _batches(steps: list[tuple[np.ndarray, int]], size: int, rng: np.random.Generator
             ) -> Iterator[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
    """(tokens (B, K, F) zero-padded, valid (B, K), labels (B,)) in shuffled batches."""
    order = rng.permutation(len(steps))
    for start in range(0, len(order), size):
        chosen = [steps[i] for i in order[start:start + size]]
        tokens, valid = padded([t for t, _ in chosen])
        labels = np.array([label for _, label in chosen])
        yield torch.from_numpy(tokens), torch.from_numpy(valid), torch.from_numpy(labels)


@dataclass(frozen=True)
class FitLog:
    epoch: int
    loss: float
    accuracy: float
    """Share of the epoch's steps whose arg-max is the teacher's move."""
    wall_s: float


def fit(steps: list[tuple[np.ndarray, int]], config: SetConfig, epochs: int, seed: int,
        lr: float = 3e-3, batch: int = 128, denoise_weight: float = 0.5,
        on_epoch: Callable[[FitLog], None] | None = None) -> tuple[torch.nn.Module,
                                                                   list[FitLog]]:
    """The scorer trained on the teacher's steps; seeded and deterministic on one thread."""
    with torch_settings(threads=1, deterministic=True, seed=seed):
        scorer = make_scorer(config)
        opt = torch.optim.Adam(scorer.parameters(), lr=lr)
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(epochs, 1))
        rng = np.random.default_rng(seed)
        logs = []
        start = time.perf_counter()
        for epoch in range(epochs):
            total, right, count = 0.0, 0, 0
            for tokens, valid, labels in _batches(steps, batch, rng):
                scores = scorer(tokens, valid).masked_fill(~valid, -1e9)
                loss = torch.nn.functional.cross_entropy(scores, labels)
                if isinstance(scorer, TokenDiffusion) and denoise_weight > 0:
                    x_0 = torch.full(valid.shape, -1.0)
                    x_0[torch.arange(len(labels)), labels] = 1.0
                    loss = loss + denoise_weight * scorer.denoising_loss(x_0, tokens, valid)
                opt.zero_grad()
                loss.backward()
                opt.step()
                total += float(loss.detach()) * len(labels)
                right += int((scores.argmax(1) == labels).sum())
                count += len(labels)
            sched.step()
            logs.append(FitLog(epoch, total / count, right / count,
                               time.perf_counter() - start))
            if on_epoch is not None:
                on_epoch(logs[-1])
        return scorer.eval(), logs
