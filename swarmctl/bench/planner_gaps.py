"""`swarmctl bench planner`: every method against LKH-3 on the paper's random instances (Table II).

Each instance is planned by every method and by LKH-3 (`lkh.lkh_tour`, best of several runs) on
the same arc-cost matrix. Gaps are per instance, then averaged and maximised per W, because a
mean hides the one mission where a planner is far off. Times are wall clock and CPU time of
this process, side by side with LKH-3's in the same run, since the machine may be shared.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from swarmctl.planner import Problem, Settings, solve
from swarmctl.planner.fitness import tour_cost, tour_distance
from swarmctl.planner.instances import paper_instance
from swarmctl.planner.lkh import lkh_tour

METHODS = ("greedy", "alg1", "alg1+ils", "best", "reference")
"""Plain greedy; Algorithm 1 alone (the paper's method, refine off); Algorithm 1 + iterated
local search (the default); `best` at the reference budget; OR-Tools guided local search."""
YARDSTICK = "lkh-3"
PAPER_REDUCTION_PCT = {10: 19.3, 20: 21.1, 30: 23.0, 40: 25.6, 50: 27.1}


@dataclass
class Row:
    targets: int
    instances: int
    seeds: list[int]
    reference_s: float
    """Budget of `best` and of OR-Tools."""
    lkh_runs: int
    cost: dict[str, float] = field(default_factory=dict)
    distance_m: dict[str, float] = field(default_factory=dict)
    ms_per_plan: dict[str, float] = field(default_factory=dict)
    """Mean wall-clock time per instance."""
    cpu_ms_per_plan: dict[str, float] = field(default_factory=dict)
    time_vs_lkh: dict[str, float] = field(default_factory=dict)
    """Mean wall time over LKH-3's mean wall time, both from this run."""
    reduction_pct: dict[str, float] = field(default_factory=dict)
    """Mean per-instance F reduction versus plain greedy."""
    gap_cost_pct: dict[str, float] = field(default_factory=dict)
    """Mean per-instance F above LKH-3."""
    worst_gap_cost_pct: dict[str, float] = field(default_factory=dict)
    """The largest per-instance F above LKH-3, and in `worst_seed` the instance it is on."""
    worst_seed: dict[str, int] = field(default_factory=dict)
    gap_distance_pct: dict[str, float] = field(default_factory=dict)
    """Mean per-instance distance above LKH-3's tour (LKH-3 minimises F, not distance)."""


def _settings(method: str, reference_s: float) -> Settings:
    if method == "greedy":
        return Settings(method="greedy")
    if method in ("reference", "best"):
        return Settings(method=method, time_limit_s=reference_s)
    return Settings(refine=method != "alg1")


def _method_run(p: Problem, method: str, reference_s: float) -> Callable[[], np.ndarray]:
    """One planning method on `p`, to be timed (settings included)."""
    return lambda: solve(p, _settings(method, reference_s))


def _lkh_run(p: Problem, lkh_runs: int) -> Callable[[], np.ndarray]:
    """LKH-3 on `p`'s arc costs, to be timed (the costs included)."""
    return lambda: lkh_tour(p.arc_costs(), lkh_runs)


def _timed(run: Callable[[], np.ndarray]) -> tuple[np.ndarray, float, float]:
    wall, cpu = time.perf_counter(), time.process_time()
    order = run()
    return order, time.perf_counter() - wall, time.process_time() - cpu


def bench_row(targets: int, instances: int, reference_s: float, lkh_runs: int,
              seed0: int = 0) -> Row:
    """Every method and LKH-3 on `instances` instances, seeds seed0, seed0 + 1, ..."""
    names = (*METHODS, YARDSTICK)
    cost: dict[str, list[float]] = {m: [] for m in names}
    dist: dict[str, list[float]] = {m: [] for m in names}
    wall: dict[str, list[float]] = {m: [] for m in names}
    cpu: dict[str, list[float]] = {m: [] for m in names}
    seeds = [seed0 + i for i in range(instances)]
    for seed in seeds:
        inst = paper_instance(targets, seed)
        p = Problem(tuple(f"T{q + 1}" for q in range(targets)), inst.east_north_m,
                    inst.task_gb, theta=0.5, rho=0.5, speed_mps=20.0, rate_gb_per_s=10.0 / 60)
        d, c = p.distances(), p.arc_costs()
        runs = {m: _method_run(p, m, reference_s) for m in METHODS}
        runs[YARDSTICK] = _lkh_run(p, lkh_runs)
        for m, run in runs.items():
            order, w_s, c_s = _timed(run)
            wall[m].append(w_s)
            cpu[m].append(c_s)
            cost[m].append(tour_cost(c, order))
            dist[m].append(tour_distance(d, order))
    row = Row(targets, instances, seeds, reference_s, lkh_runs)
    lkh_c, lkh_d, base = (np.array(x) for x in (cost[YARDSTICK], dist[YARDSTICK], cost["greedy"]))
    lkh_wall = float(np.mean(wall[YARDSTICK]))
    for m in names:
        c_m, d_m = np.array(cost[m]), np.array(dist[m])
        gap = 100 * (c_m / lkh_c - 1)
        row.cost[m] = float(c_m.mean())
        row.distance_m[m] = float(d_m.mean())
        row.ms_per_plan[m] = 1000 * float(np.mean(wall[m]))
        row.cpu_ms_per_plan[m] = 1000 * float(np.mean(cpu[m]))
        row.time_vs_lkh[m] = float(np.mean(wall[m])) / lkh_wall if lkh_wall > 0 else 0.0
        row.reduction_pct[m] = float(np.mean(100 * (1 - c_m / base)))
        row.gap_cost_pct[m] = float(gap.mean())
        row.worst_gap_cost_pct[m] = float(gap.max())
        row.worst_seed[m] = seeds[int(np.argmax(gap))]
        row.gap_distance_pct[m] = float(np.mean(100 * (d_m / lkh_d - 1)))
    return row
