"""The path planner (Section 5): F of Eqs. 24-26, Algorithm 1, and the baselines it is judged by.

`solve` works on a `Problem` (plain arrays); `plan` takes a validated mission and returns a
`swarmctl.mission.route.Route`. Everything is deterministic for a given seed, except `reference` and
`best`, which are bounded by wall-clock time.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from swarmctl.planner.construct import (
    first_target,
    nearest_neighbour,
    randomized_greedy,
    randomized_greedy_runs,
)
from swarmctl.planner.fitness import Problem, fitness, leg_terms
from swarmctl.planner.reference import guided_local_search
from swarmctl.planner.refine import refine

KICKS_PER_TARGET, MIN_KICKS = 4, 200
"""Kicks per refinement run: 4 per target, at least 200 (a longer tour needs more kicks)."""
RUNS = (4, 16)
"""Fewest and most refinement runs of the default planner."""
KICK_BUDGET = 24_000
"""Runs times kicks at most, while that leaves RUNS[0]: keeps W = 1000 well under its 3 s."""
UNLIMITED = 1 << 62
"""Runs of `best`: its deadline stops it first."""


def default_kicks(targets: int) -> int:
    """Iterated-local-search kicks per run of the default planner for W targets."""
    return max(MIN_KICKS, KICKS_PER_TARGET * targets)


def default_runs(targets: int) -> int:
    """Independent refinement runs of the default planner for W targets: 16 up to W = 375,
    then fewer, so that runs x kicks stays within KICK_BUDGET (6 at W = 1000)."""
    fewest, most = RUNS
    return max(fewest, min(most, KICK_BUDGET // default_kicks(targets)))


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
    """Kicks per refinement run; None: `default_kicks(W)`."""
    runs: int | None = None
    """Independent refinement runs, from Algorithm 1's best tours in turn; None:
    `default_runs(W)`."""


def solve(problem: Problem, settings: Settings) -> np.ndarray:
    """The visiting order (node numbers 1..W) chosen by `settings.method`.

    `best` is the default planner (same seed, same runs first) with more runs, from Algorithm
    1's next best tours in turn, until `time_limit_s` after the call began, so it is never
    worse than the default when that budget covers the default's runs; it refines even with
    `refine` off.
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
    orders, total = randomized_greedy_runs(costs, first, settings.k, settings.restarts, rng)
    starts = orders[np.argsort(total, kind="stable")]
    if not settings.refine and settings.method != "best":
        return starts[0].copy()
    kicks = default_kicks(problem.size) if settings.kicks is None else settings.kicks
    if settings.method == "best":
        return refine(costs, d, starts, UNLIMITED, kicks, rng,
                      deadline=start + settings.time_limit_s)
    runs = default_runs(problem.size) if settings.runs is None else settings.runs
    return refine(costs, d, starts, runs, kicks, rng)


__all__ = [
    "Problem",
    "Settings",
    "fitness",
    "default_kicks",
    "default_runs",
    "first_target",
    "leg_terms",
    "nearest_neighbour",
    "randomized_greedy",
    "randomized_greedy_runs",
    "refine",
    "solve",
]
