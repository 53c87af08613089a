"""Tour construction: the plain greedy baseline and the randomized greedy of Algorithm 1."""

from __future__ import annotations

import numpy as np

from swarmctl.planner.fitness import ORIGIN


def nearest_neighbour(distances: np.ndarray) -> np.ndarray:
    """The paper's plain greedy: from the origin, always fly to the nearest unvisited target."""
    n = distances.shape[0]
    visited = np.zeros(n, dtype=bool)
    visited[ORIGIN] = True
    order = np.empty(n - 1, dtype=np.int64)
    cur = ORIGIN
    for step in range(n - 1):
        row = np.where(visited, np.inf, distances[cur])
        cur = int(np.argmin(row))
        visited[cur] = True
        order[step] = cur
    return order


def first_target(distances: np.ndarray, task_gb: np.ndarray) -> int:
    """q(1) = argmax_q L_q / D(q, origin) (Algorithm 1, line 3); ties go to the first in file.

    A target on the origin itself has ratio +inf (or 0 when its task is empty too).
    """
    d = distances[ORIGIN, 1:]
    load = np.asarray(task_gb, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(d > 0, load / np.where(d > 0, d, 1.0), np.where(load > 0, np.inf, 0.0))
    return int(np.argmax(ratio)) + 1


def randomized_greedy(
    costs: np.ndarray, first: int, k: int, restarts: int, rng: np.random.Generator
) -> tuple[np.ndarray, float]:
    """Algorithm 1 with `restarts` independent runs; returns the best order and its F."""
    orders, total = randomized_greedy_runs(costs, first, k, restarts, rng)
    r = int(np.argmin(total))
    return orders[r].copy(), float(total[r])


def randomized_greedy_runs(
    costs: np.ndarray, first: int, k: int, restarts: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Algorithm 1's `restarts` independent runs: every run's order (restarts, W) and its F.

    Every run starts at `first`; at each step k unvisited targets are drawn at random (all of
    them when at most k remain) and the one whose leg adds the least F is next. The runs are
    vectorised: row r of `pool` holds run r's unvisited targets in its first `m` columns, and
    a partial Fisher-Yates shuffle moves a uniform k-subset of them to columns m-k..m-1.
    """
    n = costs.shape[0]
    w = n - 1
    rows = np.arange(restarts)
    others = np.array([q for q in range(1, n) if q != first], dtype=np.int64)
    pool = np.tile(others, (restarts, 1))
    order = np.empty((restarts, w), dtype=np.int64)
    order[:, 0] = first
    cur = np.full(restarts, first, dtype=np.int64)
    total = np.full(restarts, costs[ORIGIN, first])
    for step in range(1, w):
        m = w - step
        if m > k:
            for j in range(k):
                pick = rng.integers(0, m - j, size=restarts)
                last = m - 1 - j
                tmp = pool[rows, pick]
                pool[rows, pick] = pool[:, last]
                pool[:, last] = tmp
            lo = m - k
        else:
            lo = 0
        cand = pool[:, lo:m]
        leg = costs[cur[:, None], cand]
        best = np.argmin(leg, axis=1)
        chosen = cand[rows, best]
        total += leg[rows, best]
        col = lo + best
        pool[rows, col] = pool[:, m - 1]
        pool[:, m - 1] = chosen
        order[:, step] = chosen
        cur = chosen
    total += costs[cur, ORIGIN]
    return order, total
