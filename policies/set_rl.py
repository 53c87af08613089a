"""Pure RL for the any-swarm policy (`policies.set_actor`): learnt from the outcome of its own
decisions, with no teacher, at any swarm size.

A decision is one episode of a few steps (the pipeline decoder's moves), and every step shares
one outcome: the U (Eq. 19) of the pipeline the moves built, the team objective that the
per-agent rewards of Eqs. 33-35 split up. The environment is an exact, cheap model, so a
move's credit is measured rather than learnt by a critic: at every step of a pipeline the
policy walks (now and then taking a random move among its best, to visit other steps), each
of its `candidates` best moves is tried, the pipeline is completed by the policy itself, and
the U that completion reaches is the move's return. The policy then learns to put its
probability on the moves with the highest return (cross-entropy towards them, ties shared):
one step of approximate policy iteration a round, with the latest rounds' steps kept as a
window. Arg-max decoding, as `SetPolicy` decides, is what is evaluated.

The scorer starts from its prior (the arg-max of the system model's look-ahead estimate, as
the untrained `set-prior`), so learning begins from a pipeline that completes; nothing an
oracle or a search produced enters.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import torch
import torch.nn.functional as F

from policies.env.decision import DecisionState, execute
from policies.pipeline import LookAhead, Move, Step, lookahead, terminal_constants, walk
from policies.set_actor import SetConfig, StepTokens, make_scorer, step_tokens
from policies.set_train import MODELS, padded, train_seed
from policies.torch_state import torch_settings

if TYPE_CHECKING:
    from policies.env.swarm_env import SwarmEnv

RL_SIZES = (2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 16, 24, 32, 48, 64)


def validation_seed(k: int) -> int:
    """Apart from the training states (`train_seed`, below 4e9) and the evaluation's."""
    return 4 * 10**9 + k


@dataclass(frozen=True)
class RLConfig:
    rounds: int = 150
    states: int = 48
    """Decisions per round, each at a size and DNN drawn from `sizes` and `models`."""
    candidates: int = 12
    """Moves tried at each visited step: the policy's best by score."""
    explore: float = 0.3
    """The chance, at each step of the walked pipeline, of a random move among them."""
    window: int = 4000
    """Credited steps kept: the latest rounds'."""
    epochs: int = 1
    """Passes over the window per round."""
    lr: float = 1e-3
    batch: int = 128
    validation_states: int = 64
    """Fixed held-aside decisions (`validation_seed`) on which the arg-max policy is scored."""
    validate_every: int = 5
    sizes: tuple[int, ...] = RL_SIZES
    models: tuple[tuple[str, int], ...] = field(default=MODELS)


@dataclass(frozen=True)
class RLStep:
    """One visited step: its tokens and the share of the credit each move earned (the
    moves whose rollouts ended with the highest U share it equally)."""

    tokens: np.ndarray
    target: np.ndarray


@dataclass(frozen=True)
class RoundLog:
    round: int
    gain: float
    """Mean over the round's decisions of the arg-max pipeline's U less U of assigning
    nothing, before the round's update."""
    improved: float
    """Mean over the visited steps of how much the best move's rollout beat the arg-max
    move's: what the round's credit can teach."""
    validation_gain: float
    """The arg-max policy's mean gain on the validation decisions, before the round's
    update (NaN on rounds that do not validate)."""
    steps: int
    wall_s: float


Pick = Callable[[Step, np.ndarray], int]
"""(step, log-probabilities of its moves) -> the move taken."""


class _Sampler:
    """Pipelines of one decision under the current scores; a step that several pipelines
    reach is tokenised and scored once."""

    def __init__(self, state: DecisionState, score: Callable[[np.ndarray], np.ndarray]) -> None:
        self.state = state
        self.score = score
        const = terminal_constants(state)
        self.prepared: tuple[LookAhead, np.ndarray] = (lookahead(state, const), const)
        self.cache: dict[Step, tuple[StepTokens, np.ndarray]] = {}

    def at(self, step: Step) -> tuple[StepTokens, np.ndarray]:
        """The step's moves and their scores' log-softmax."""
        if step not in self.cache:
            ahead, const = self.prepared
            tokens = step_tokens(self.state, step, ahead, const)
            logp = np.zeros(0)
            if len(tokens.cut):  # log-softmax, shifted by the top score so exp cannot underflow
                shifted = self.score(tokens.tokens)
                shifted = shifted - shifted.max()
                logp = shifted - math.log(float(np.exp(shifted).sum()))
            self.cache[step] = (tokens, logp)
        return self.cache[step]

    def pipeline(self, pick: Pick) -> tuple[float, list[tuple[Step, int]]]:
        """(U, the (step, move) pairs taken) of the pipeline `pick` builds."""
        taken: list[tuple[Step, int]] = []

        def choose(step: Step, _ahead: LookAhead, _const: np.ndarray) -> Move | None:
            at, logp = self.at(step)
            if len(at.cut) == 0:
                return None
            k = pick(step, logp)
            taken.append((step, k))
            end, nxt = int(at.cut[k]), int(at.nxt[k])
            return end, nxt, at.grid.both[:, end, nxt]

        assignment = walk(self.state, choose, self.prepared)
        return execute(self.state, assignment).utility, taken

    def greedy(self, forced: dict[Step, int] | None = None) -> float:
        """U of the arg-max pipeline, with the moves in `forced` taken where it reaches them."""
        forced = forced or {}
        return self.pipeline(lambda step, logp: forced.get(step, int(np.argmax(logp))))[0]


def credit(state: DecisionState, score: Callable[[np.ndarray], np.ndarray], candidates: int,
           explore: float, rng: np.random.Generator) -> tuple[list[RLStep], float, float]:
    """(the credited steps, the arg-max pipeline's U, the mean improvement of its steps) on
    one decision. A pipeline is walked by the policy, a move now and then at random among
    its `candidates` best (`explore`: the chance at each step); at each step it visits,
    each of those moves is tried and the pipeline completed by the policy, and what that
    pipeline's U is is the move's credit."""
    sampler = _Sampler(state, score)
    greedy = sampler.greedy()

    def walker(step: Step, logp: np.ndarray) -> int:
        best = int(np.argmax(logp))
        if rng.random() >= explore or len(logp) < 2:
            return best
        return int(rng.choice(np.argsort(-logp, kind="stable")[:candidates]))

    _, path = sampler.pipeline(walker)
    steps, gains = [], []
    for i, (step, _own) in enumerate(path):
        at, logp = sampler.at(step)
        tried = np.argsort(-logp, kind="stable")[:candidates]
        before = dict(path[:i])
        utility = np.array([sampler.greedy({**before, step: int(k)}) for k in tried])
        top = utility >= utility.max() - 1e-12
        target = np.zeros(len(logp), np.float32)
        target[tried[top]] = 1.0 / top.sum()
        steps.append(RLStep(at.tokens, target))
        gains.append(float(utility.max() - utility[0]))
    return steps, greedy, float(np.mean(gains)) if gains else 0.0


def _batches(steps: list[RLStep], size: int, rng: np.random.Generator
             ) -> Iterator[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
    """(tokens (B, K, F) zero-padded, valid (B, K), targets (B, K)), each batch of steps
    with similar numbers of moves (a step at N = 64 has a hundred times the moves of one at
    N = 2, and padding every batch to the widest cost most of an update)."""
    by_width = sorted(rng.permutation(len(steps)), key=lambda i: len(steps[i].tokens))
    groups = [by_width[i:i + size] for i in range(0, len(by_width), size)]
    for g in rng.permutation(len(groups)):
        chosen = [steps[i] for i in groups[g]]
        tokens, valid = padded([s.tokens for s in chosen])
        target = np.zeros(valid.shape, np.float32)
        for row, s in enumerate(chosen):
            target[row, :len(s.target)] = s.target
        yield torch.from_numpy(tokens), torch.from_numpy(valid), torch.from_numpy(target)


def _update(scorer: torch.nn.Module, opt: torch.optim.Optimizer, steps: list[RLStep],
            config: RLConfig, rng: np.random.Generator) -> None:
    """Cross-entropy of each step's move probabilities against its credit shares."""
    for _ in range(config.epochs):
        for tokens, valid, target in _batches(steps, config.batch, rng):
            logp = F.log_softmax(scorer(tokens, valid).masked_fill(~valid, -1e9), dim=1)
            loss = -(target * logp).sum(1).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()


def train_rl(config: RLConfig, scorer_config: SetConfig, seed: int,
             on_round: Callable[[RoundLog], None] | None = None
             ) -> tuple[torch.nn.Module, list[RoundLog]]:
    """The scorer trained by reward alone; seeded and deterministic on one thread."""
    from policies.train import EnvSpec

    with torch_settings(threads=1, deterministic=True, seed=seed):
        scorer = make_scorer(scorer_config)
        opt = torch.optim.Adam(scorer.parameters(), lr=config.lr)

        def score(tokens: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                return scorer(torch.from_numpy(tokens)).numpy()

        envs: dict[tuple[int, str, int], SwarmEnv] = {}
        combos = [(n, m) for n in config.sizes for m in config.models]

        def draw(pick: np.random.Generator, env_seed: int) -> tuple[DecisionState, float]:
            """A decision at a drawn size and DNN, and U of assigning nothing there."""
            n, (model, size) = combos[int(pick.integers(len(combos)))]
            if (n, model, size) not in envs:
                envs[n, model, size] = EnvSpec(n_uavs=n, model=model, input_size=size).make()
            env = envs[n, model, size]
            env.reset(seed=env_seed)
            return env.decision, env.evaluate(env.decode({})).utility

        pick = np.random.default_rng(validation_seed(0))
        held = [draw(pick, validation_seed(k)) for k in range(config.validation_states)]
        rng = np.random.default_rng(seed)
        logs: list[RoundLog] = []
        window: list[RLStep] = []
        start = time.perf_counter()
        for r in range(config.rounds):
            scorer.eval()
            validation = math.nan
            if r % config.validate_every == 0 or r == config.rounds - 1:
                validation = float(np.mean([_Sampler(s, score).greedy() - nothing
                                            for s, nothing in held]))
            steps: list[RLStep] = []
            gains, improved = [], []
            for i in range(config.states):
                state, nothing = draw(rng, train_seed(seed, r * config.states + i))
                credited, greedy, better = credit(state, score, config.candidates,
                                                  config.explore, rng)
                steps += credited
                gains.append(greedy - nothing)
                improved.append(better)
            window = (window + steps)[-config.window:]
            scorer.train()
            _update(scorer, opt, window, config, rng)
            logs.append(RoundLog(r, float(np.mean(gains)), float(np.mean(improved)),
                                 validation, len(steps), time.perf_counter() - start))
            if on_round is not None:
                on_round(logs[-1])
        return scorer.eval(), logs
