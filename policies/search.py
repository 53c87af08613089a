"""Anytime beam search over a decision's stages: a teacher and a baseline where the exact
dynamic programme (`policies.oracle`, 2^(N-1) follower sets) is out of reach.

The search builds pipelines as `policies.pipeline.decode` does, one step at a time from the
holder of the data, and reads the same system model: each step's `moves` (stage values and
C3-C7 masks) and the relaxed-chain estimate of the U a move can end with
(`estimate_totals`, estimate 1). A pass of width K keeps, at every depth, the K partial
pipelines whose estimate is highest; every time a holder can send the result home, that
complete assignment is scored exactly (`Moves.end_total`, which is U). Passes of width
1, 2, 4, ... run until the wall-clock budget is spent; the best assignment of all passes
is the answer. The first pass always runs to the end, so any budget gives a pipeline; a
pass whose width holds every node of every depth is exhaustive, and the search stops there.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from policies.env.assignment import LEADER, Assignment
from policies.env.decision import DecisionState
from policies.pipeline import (
    LookAhead,
    Step,
    advance,
    estimate_totals,
    lookahead,
    moves,
    terminal_constants,
)

DEFAULT_BUDGET_S = 0.002
"""A decision's budget where none is given: what a learned policy's decision takes."""


@dataclass(frozen=True)
class SearchResult:
    assignment: Assignment
    utility: float
    """U of `assignment`, exactly (Eq. 19)."""
    width: int
    """The widest pass that finished."""
    expansions: int
    """Partial pipelines expanded over all passes."""
    exhaustive: bool
    """A finished pass never had to drop a node: `assignment` is optimal."""


@dataclass(frozen=True)
class _Node:
    step: Step
    uavs: tuple[int, ...]
    ends: tuple[int, ...]


def beam_search(state: DecisionState, budget_s: float, *, max_width: int = 1 << 16
                ) -> SearchResult:
    """The best assignment the passes find within `budget_s` seconds of wall clock (the
    first pass runs whatever the budget). `max_width` caps the widest pass."""
    deadline = time.perf_counter() + budget_s
    const = terminal_constants(state)
    ahead = lookahead(state, const)
    best = (float(const[0]), Assignment())  # assigning nothing
    expansions, width, done = 0, 1, 0
    exhaustive = False
    while True:
        outcome = _pass(state, ahead, const, width, None if done == 0 else deadline)
        if outcome is None:  # out of time inside the pass
            break
        found, count, dropped = outcome
        expansions += count
        done = width
        if found[0] > best[0]:
            best = found
        if not dropped:
            exhaustive = True
            break
        if width >= max_width or time.perf_counter() >= deadline:
            break
        width *= 2
    return SearchResult(best[1], best[0], done, expansions, exhaustive)


def _pass(state: DecisionState, ahead: LookAhead, const: np.ndarray, width: int,
          deadline: float | None) -> tuple[tuple[float, Assignment], int, bool] | None:
    """One pass of `width`: (best complete assignment, nodes expanded, whether any node was
    dropped), or None if `deadline` passed first."""
    best = (-np.inf, Assignment())
    beam = [_Node(Step.first(), (), ())]
    expanded, dropped = 0, False
    while beam:
        scores, children = [], []
        for node in beam:
            if deadline is not None and time.perf_counter() > deadline:
                return None
            expanded += 1
            step = node.step
            grid = moves(state, step, ahead, const)
            homes = np.flatnonzero(grid.mask[:, LEADER])
            if homes.size:
                b = int(homes[np.argmax(grid.end_total[homes])])
                if grid.end_total[b] > best[0]:
                    best = (float(grid.end_total[b]), _assignment(node, b))
            open_moves = grid.mask.copy()
            open_moves[:, LEADER] = False
            b_idx, v_idx = np.nonzero(open_moves)
            if b_idx.size == 0:
                continue
            estimate = estimate_totals(step, ahead, grid, const)[1]  # [v, b]
            scores.append(estimate[v_idx, b_idx])
            children += [(node, grid, int(b), int(v)) for b, v in zip(b_idx, v_idx,
                                                                      strict=True)]
        if not children:
            break
        score = np.concatenate(scores)
        keep = np.arange(len(children))
        if len(children) > width:
            dropped = True
            keep = np.argpartition(-score, width - 1)[:width]
        beam = []
        for i in keep:
            node, grid, b, v = children[i]
            ran = b > node.step.start
            beam.append(_Node(advance(node.step, b, v, grid.both[:, b, v]),
                              node.uavs + ((node.step.holder,) if ran else ()),
                              node.ends + ((b,) if ran else ())))
    return best, expanded, dropped


def _assignment(node: _Node, end: int) -> Assignment:
    """The node's pipeline with its holder's stage ending at `end` and going home."""
    if end > node.step.start:
        return Assignment(node.uavs + (node.step.holder,), node.ends + (end,))
    return Assignment(node.uavs, node.ends)
