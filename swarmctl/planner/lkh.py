"""LKH-3 (Helsgaun) through elkai: the bench's yardstick, on the same asymmetric arc costs as F.

elkai rounds a full matrix to integers, and LKH-3 multiplies arc costs by its PRECISION (100)
inside 32-bit integers, so the matrix is scaled so that its largest arc is SCALE_TO first: each
leg is then off by at most 0.5 / SCALE_TO of the largest arc. LKH-3, and so elkai, is licensed
for academic and non-commercial use only; no planning method depends on it, only the bench.
"""

from __future__ import annotations

import numpy as np

from swarmctl.planner.fitness import tour_cost

SCALE_TO = 1_000_000
"""Largest arc after scaling: fine rounding, and 100x that still fits LKH-3's int costs."""


def lkh_tour(costs: np.ndarray, runs: int) -> np.ndarray:
    """Best visiting order LKH-3 finds in `runs` runs (default parameters, seeded, so fixed).
    ImportError, saying how to install it, without the `bench` extra."""
    try:
        import elkai
    except ImportError:
        raise ImportError("LKH-3 comes with the bench extra: pip install -e '.[bench]' "
                          "(elkai; academic and non-commercial use only)") from None

    n = costs.shape[0]
    if n <= 3:  # elkai needs 3 nodes; with 1 or 2 targets there is at most one other order
        orders = [np.arange(1, n, dtype=np.int64), np.arange(n - 1, 0, -1, dtype=np.int64)]
        return min(orders, key=lambda o: tour_cost(costs, o))
    top = float(costs.max())
    matrix = np.rint(costs * (SCALE_TO / top if top > 0 else 1.0)).astype(np.int64)
    np.fill_diagonal(matrix, 0)
    cycle = elkai.DistanceMatrix(matrix.tolist()).solve_tsp(runs=runs)[:-1]
    start = cycle.index(0)
    return np.asarray(cycle[start + 1 :] + cycle[:start], dtype=np.int64)
