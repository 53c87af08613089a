"""The path planner (Section 5): F of Eqs. 24-26, Algorithm 1, and the baselines it is judged by.

`solve` works on a `Problem` (plain arrays); `plan` takes a validated mission and returns a
`swarmctl.mission.route.Route`. Everything is deterministic for a given seed, except `reference` and
`best`, which are bounded by wall-clock time.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from swarmctl.planner.construct import first_target, nearest_neighbour, randomized_greedy
from swarmctl.planner.fitness import Problem, fitness, leg_terms
from swarmctl.planner.reference import guided_local_search
from swarmctl.planner.refine import refine

KICKS = (150, 3000)
"""Fewest and most kicks of the default refinement; in between W^3 / 800 (`default_kicks`)."""
SMALL = (50, 450)
"""Below 50 targets, which have no time target, 450 kicks: 150 left W = 40 stuck (docs)."""
KICK_WORK = 1_500_000
"""Kicks times W at most: a kick costs more on a longer tour, and this keeps W = 1000 < 3 s."""
UNLIMITED = 1 << 62
"""Kicks of `best`: its deadline stops it first."""


def default_kicks(targets: int) -> int:
    """Iterated-local-search kicks of the default planner for W targets.

    The floor keeps W = 50 near its 100 ms target, smaller tours get more; W^3 / 800 then
    grows quickly, to 3000 at W = 134-500, and KICK_WORK bounds the time beyond
    (docs/planner.md).
    """
    low, high = KICKS
    below, small = SMALL
    if targets < below:
        return small
    return min(high, KICK_WORK // targets, max(low, targets**3 // 800))


@dataclass(frozen=True)
class Settings:
    """The planner fields of a mission file that `solve` needs."""

    method: str = "randomized-greedy"
    k: int = 5
    restarts: int = 64
    seed: int = 1
    refine: bool = True
    time_limit_s: float = 2.0
    kicks: int | None = None
    """None: `default_kicks(W)`."""


def solve(problem: Problem, settings: Settings) -> np.ndarray:
    """The visiting order (node numbers 1..W) chosen by `settings.method`.

    `best` is the default planner (same seed, same kicks first) kicking on until
    `time_limit_s` after the call began, so it is never worse than the default when that
    budget covers the default's run; it refines even with `refine` off.
    """
    start = time.perf_counter()
    d = problem.distances()
    if settings.method == "greedy":
        return nearest_neighbour(d)
    costs = problem.arc_costs(d)
    if settings.method == "reference":
        return guided_local_search(costs, settings.time_limit_s)
    if settings.method not in ("randomized-greedy", "best"):
        raise ValueError(f"unknown planner method {settings.method!r}")
    rng = np.random.default_rng(settings.seed)
    first = first_target(d, problem.task_gb)
    order, _ = randomized_greedy(costs, first, settings.k, settings.restarts, rng)
    if settings.method == "best":
        return refine(costs, d, order, kicks=UNLIMITED, rng=rng,
                      deadline=start + settings.time_limit_s)
    if settings.refine:
        kicks = default_kicks(problem.size) if settings.kicks is None else settings.kicks
        order = refine(costs, d, order, kicks=kicks, rng=rng)
    return order


__all__ = [
    "Problem",
    "Settings",
    "fitness",
    "default_kicks",
    "first_target",
    "leg_terms",
    "nearest_neighbour",
    "randomized_greedy",
    "refine",
    "solve",
]
