"""The reference: OR-Tools routing with guided local search on the same arc costs as F.

Guided local search runs until its time limit, so its result is the best known within that
budget, not a proven optimum, and it can differ between machines of different speed.
"""

from __future__ import annotations

import numpy as np

SCALE = 1000.0
"""OR-Tools takes integer arc costs: F's arcs in thousandths (F is ~1e4..1e6 here)."""


def guided_local_search(costs: np.ndarray, time_limit_s: float) -> np.ndarray:
    """Best order found by OR-Tools (cheapest-arc start, GLS) within `time_limit_s`."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n = costs.shape[0]
    if n <= 2:
        return np.arange(1, n, dtype=np.int64)
    manager = pywrapcp.RoutingIndexManager(n, 1, 0)
    routing = pywrapcp.RoutingModel(manager)
    matrix = np.rint(costs * SCALE).astype(np.int64)
    np.fill_diagonal(matrix, 0)
    arc = routing.RegisterTransitMatrix(matrix.tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(arc)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    )
    params.time_limit.FromMilliseconds(max(1, int(time_limit_s * 1000)))
    solution = routing.SolveWithParameters(params)
    if solution is None:
        raise RuntimeError("OR-Tools found no tour")
    order = []
    index = solution.Value(routing.NextVar(routing.Start(0)))
    while not routing.IsEnd(index):
        order.append(manager.IndexToNode(index))
        index = solution.Value(routing.NextVar(index))
    return np.asarray(order, dtype=np.int64)
