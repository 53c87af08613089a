"""The path planner (Section 5): F of Eqs. 24-26, Algorithm 1, and the baselines it is judged by.

`solve` works on a `Problem` (plain arrays); `plan` takes a validated mission and returns a
`swarmctl.route.Route`. Everything is deterministic for a given seed, except `reference`, which
is bounded by wall-clock time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmctl.planner.construct import first_target, nearest_neighbour, randomized_greedy
from swarmctl.planner.fitness import Problem, fitness, leg_terms
from swarmctl.planner.reference import guided_local_search
from swarmctl.planner.refine import refine

KICKS = 16
"""Iterated-local-search rounds after 2-opt/Or-opt: enough to reach ~0.1 % of the reference at
W = 50 (docs/planner.md) while staying far inside 50 ms."""


@dataclass(frozen=True)
class Settings:
    """The planner fields of a mission file that `solve` needs."""

    method: str = "randomized-greedy"
    k: int = 5
    restarts: int = 64
    seed: int = 1
    refine: bool = True
    time_limit_s: float = 2.0
    kicks: int = KICKS


def solve(problem: Problem, settings: Settings) -> np.ndarray:
    """The visiting order (node numbers 1..W) chosen by `settings.method`."""
    d = problem.distances()
    if settings.method == "greedy":
        return nearest_neighbour(d)
    costs = problem.arc_costs(d)
    if settings.method == "reference":
        return guided_local_search(costs, settings.time_limit_s)
    if settings.method != "randomized-greedy":
        raise ValueError(f"unknown planner method {settings.method!r}")
    rng = np.random.default_rng(settings.seed)
    first = first_target(d, problem.task_gb)
    order, _ = randomized_greedy(costs, first, settings.k, settings.restarts, rng)
    if settings.refine:
        order = refine(costs, d, order, kicks=settings.kicks, rng=rng)
    return order


__all__ = [
    "Problem",
    "Settings",
    "fitness",
    "first_target",
    "leg_terms",
    "nearest_neighbour",
    "randomized_greedy",
    "refine",
    "solve",
]
