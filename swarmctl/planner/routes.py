"""Missions in, `Route`s out: the bridge between the mission schema and the pure planner."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from swarmctl.mission.files import Mission
from swarmctl.mission.route import ORIGIN_ID, Leg, Route, Stop
from swarmctl.planner import Problem, Settings, fitness, leg_terms, solve


def problem_of(mission: Mission) -> Problem:
    """The planning problem of a mission: targets in its local frame, Table II weights."""
    pl = mission.planner
    return Problem(
        ids=tuple(t.id for t in mission.targets),
        east_north_m=np.asarray(mission.target_positions(), dtype=float).reshape(-1, 2),
        task_gb=np.asarray([t.task_gb for t in mission.targets], dtype=float),
        theta=pl.theta,
        rho=pl.rho,
        speed_mps=mission.speed_mps,
        rate_gb_per_s=pl.processing_rate_gb_per_min / 60.0,
    )


def settings_of(mission: Mission, method: str | None = None) -> Settings:
    pl = mission.planner
    return Settings(method=method or pl.method, k=pl.k, restarts=pl.restarts, seed=pl.seed,
                    refine=pl.refine, time_limit_s=pl.time_limit_s)


def to_route(problem: Problem, order: Sequence[int] | np.ndarray, mission: str, method: str,
             seed: int) -> Route:
    """Stops with their C8 hover times and legs with t_next and t_q, for a visiting order."""
    legs = leg_terms(problem, order)
    names = (ORIGIN_ID, *(problem.ids[q - 1] for q in legs.nodes[1:-1]), ORIGIN_ID)
    stops = tuple(
        Stop(
            id=problem.ids[q - 1],
            east_m=float(problem.east_north_m[q - 1][0]),
            north_m=float(problem.east_north_m[q - 1][1]),
            task_gb=float(problem.task_gb[q - 1]),
            hover_s=float(legs.hover_s[i + 1]),
        )
        for i, q in enumerate(legs.nodes[1:-1])
    )
    leg_list = tuple(
        Leg(names[j], names[j + 1], float(legs.distance_m[j]), float(legs.t_next_s[j]),
            float(legs.t_q_s[j]))
        for j in range(len(legs.distance_m))
    )
    return Route(mission=mission, method=method, seed=seed, stops=stops, legs=leg_list,
                 cost=fitness(problem, order), distance_m=float(legs.distance_m.sum()))


def plan(mission: Mission, method: str | None = None) -> Route:
    """Plan `mission` with its planner settings (or another `method`, e.g. the greedy baseline)."""
    problem = problem_of(mission)
    settings = settings_of(mission, method)
    order = solve(problem, settings)
    return to_route(problem, order, mission.name, settings.method, settings.seed)
