"""Refinement on F: independent runs of local search (2-opt, Or-opt, Or-3opt) and kicks.

The moves and kicks are the compiled kernel `ils.Tour`; this module picks the candidate lists,
the starts and the seeds of the runs, and keeps to a deadline. Several short runs from
different starts beat one long run of the same kicks: a single run can sink into a funnel that
no double bridge leaves (docs/planner.md, round 4).
"""

from __future__ import annotations

import time

import numpy as np

from swarmctl.planner.ils import Tour

KICK_BATCH = 32
"""Kicks between two looks at the clock when a deadline is set."""


def neighbour_lists(distances: np.ndarray, count: int) -> np.ndarray:
    """For each node, the `count` nearest targets (origin excluded), nearest first."""
    n = distances.shape[0]
    count = min(count, n - 2)
    d = distances[:, 1:].copy()
    d[np.arange(1, n), np.arange(0, n - 1)] = np.inf
    part = np.argpartition(d, count - 1, axis=1)[:, :count]
    rows = np.arange(n)[:, None]
    near: np.ndarray = part[rows, np.argsort(d[rows, part], axis=1, kind="stable")] + 1
    return np.ascontiguousarray(near, dtype=np.int64)


def refine(
    costs: np.ndarray,
    distances: np.ndarray,
    starts: np.ndarray,
    runs: int = 1,
    kicks: int = 0,
    rng: np.random.Generator | None = None,
    neighbours: int = 10,
    deadline: float | None = None,
) -> np.ndarray:
    """The best of `runs` independent runs, each local search then `kicks` kicks of iterated
    local search from `starts[r % len(starts)]` (`starts`: (S, W) orders, best first).

    A kick is kept only if local search from it ends with a lower F, so no run ends above its
    start. Each run's kicks follow its own seed, drawn in turn from `rng`, so a run is fixed
    by (`rng`, its number). With a `deadline` (a `time.perf_counter()` value) kicks and runs
    also stop when it has passed; the first run's descent always completes. So more runs, or
    a later deadline, replay a shorter call first and are never worse.
    """
    starts = np.atleast_2d(np.asarray(starts, dtype=np.int64))
    if starts.shape[1] < 3:
        return starts[0].copy()
    rng = rng or np.random.default_rng(0)
    nbrs = neighbour_lists(distances, neighbours)
    best: tuple[float, np.ndarray] | None = None
    for run in range(runs):
        if run and deadline is not None and time.perf_counter() >= deadline:
            break
        tour = Tour(costs, starts[run % len(starts)], nbrs, int(rng.integers(2**63)))
        tour.local_search()
        if starts.shape[1] >= 8:
            _kick(tour, kicks, deadline)
        if best is None or tour.cost < best[0]:
            best = (tour.cost, np.asarray(tour.nodes[1:-1], dtype=np.int64))
    assert best is not None
    return best[1]


def _kick(tour: Tour, kicks: int, deadline: float | None) -> None:
    if deadline is None:
        tour.kick(kicks)
        return
    done = 0
    while done < kicks and time.perf_counter() < deadline:
        batch = min(KICK_BATCH, kicks - done)
        tour.kick(batch)
        done += batch
