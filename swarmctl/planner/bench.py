"""`swarmctl bench planner`: the four planners on the paper's random instances (Table II)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from swarmctl.planner import Problem, Settings, solve
from swarmctl.planner.fitness import tour_cost, tour_distance
from swarmctl.planner.instances import paper_instance

METHODS = ("greedy", "alg1", "alg1+2opt", "reference")
"""Plain greedy; Algorithm 1 alone (refine off); Algorithm 1 + 2-opt/Or-opt (the default);
OR-Tools guided local search."""
PAPER_REDUCTION_PCT = {10: 19.3, 20: 21.1, 30: 23.0, 40: 25.6, 50: 27.1}


@dataclass
class Row:
    targets: int
    instances: int
    reference_s: float
    cost: dict[str, float] = field(default_factory=dict)
    distance_m: dict[str, float] = field(default_factory=dict)
    ms_per_plan: dict[str, float] = field(default_factory=dict)
    reduction_pct: dict[str, float] = field(default_factory=dict)
    """Mean per-instance F reduction versus plain greedy."""
    gap_cost_pct: dict[str, float] = field(default_factory=dict)
    """Mean per-instance F above the reference."""
    gap_distance_pct: dict[str, float] = field(default_factory=dict)


def _settings(method: str, reference_s: float) -> Settings:
    if method == "greedy":
        return Settings(method="greedy")
    if method == "reference":
        return Settings(method="reference", time_limit_s=reference_s)
    return Settings(refine=method != "alg1")


def bench_row(targets: int, instances: int, reference_s: float, seed0: int = 0) -> Row:
    """Mean F, distance and runtime of every method over `instances` seeded instances."""
    cost = {m: [] for m in METHODS}
    dist = {m: [] for m in METHODS}
    secs = {m: [] for m in METHODS}
    for i in range(instances):
        inst = paper_instance(targets, seed0 + i)
        p = Problem(tuple(f"T{q + 1}" for q in range(targets)), inst.east_north_m,
                    inst.task_gb, theta=0.5, rho=0.5, speed_mps=20.0, rate_gb_per_s=10.0 / 60)
        d, c = p.distances(), p.arc_costs()
        for m in METHODS:
            t0 = time.perf_counter()
            order = solve(p, _settings(m, reference_s))
            secs[m].append(time.perf_counter() - t0)
            cost[m].append(tour_cost(c, order))
            dist[m].append(tour_distance(d, order))
    row = Row(targets, instances, reference_s)
    ref_c, ref_d, base = (np.array(x) for x in (cost["reference"], dist["reference"],
                                                   cost["greedy"]))
    for m in METHODS:
        c_m, d_m = np.array(cost[m]), np.array(dist[m])
        row.cost[m] = float(c_m.mean())
        row.distance_m[m] = float(d_m.mean())
        row.ms_per_plan[m] = 1000 * float(np.mean(secs[m]))
        row.reduction_pct[m] = float(np.mean(100 * (1 - c_m / base)))
        row.gap_cost_pct[m] = float(np.mean(100 * (c_m / ref_c - 1)))
        row.gap_distance_pct[m] = float(np.mean(100 * (d_m / ref_d - 1)))
    return row
