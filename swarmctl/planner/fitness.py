"""The planning problem and its fitness F (Eqs. 24-26), as pure functions of a visiting order.

Node 0 is the mission origin; nodes 1..W are the targets in file order. A tour is the order of
the targets (node numbers, origin excluded); it starts and ends at the origin.

Aggregation (docs/planner.md): every leg j, from node a to node b, has
t_next = D_ab / nu (Eq. 8) and t_q = L_a / upsilon (Eq. 24, 0 at the origin), and
Delta_t_j = t_next - t_q. C8 (t_q <= t_next) is kept by hovering at a for
max(0, t_q - t_next) before leaving, so a leg's time mismatch |Delta_t_j| is either idle
processing (the swarm still flies when the data is done) or hover (it waits for the data).
F = theta * D_total + rho * sum_j |Delta_t_j|   (Eq. 25), metres and seconds.
Every term depends on the leg's two ends only, so F is an asymmetric TSP with arc costs
`arc_costs()`; every planner here minimises that same matrix.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

ORIGIN = 0


@dataclass(frozen=True)
class Problem:
    """Targets in the local east/north frame of the origin, with the weights of Eq. 25."""

    ids: tuple[str, ...]
    east_north_m: np.ndarray
    """(W, 2) positions of the targets, metres from the origin."""
    task_gb: np.ndarray
    """(W,) L_q, data collected at each target."""
    theta: float
    rho: float
    speed_mps: float
    """nu, cruise speed."""
    rate_gb_per_s: float
    """upsilon_q, the swarm's processing rate."""

    @property
    def size(self) -> int:
        return len(self.ids)

    def positions(self) -> np.ndarray:
        """(W+1, 2) node positions, the origin first."""
        return np.vstack([np.zeros((1, 2)), np.asarray(self.east_north_m, dtype=float)])

    def processing_s(self) -> np.ndarray:
        """(W+1,) t_q = L_q / upsilon_q per node (Eq. 24); 0 at the origin."""
        return np.concatenate([[0.0], np.asarray(self.task_gb, dtype=float) / self.rate_gb_per_s])

    def distances(self) -> np.ndarray:
        """(W+1, W+1) Euclidean distances between nodes, computed once per plan."""
        p = self.positions()
        return np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])

    def arc_costs(self, distances: np.ndarray | None = None) -> np.ndarray:
        """(W+1, W+1) cost of flying a -> b: theta*D_ab + rho*|D_ab/nu - t_q(a)|."""
        d = self.distances() if distances is None else distances
        t_q = self.processing_s()
        return self.theta * d + self.rho * np.abs(d / self.speed_mps - t_q[:, None])


@dataclass(frozen=True)
class LegTerms:
    """Per-leg quantities of a closed tour, legs in flying order (origin first and last)."""

    nodes: np.ndarray
    """(W+2,) origin, targets in order, origin."""
    distance_m: np.ndarray
    t_next_s: np.ndarray
    t_q_s: np.ndarray
    hover_s: np.ndarray
    """Hover at the leg's start so that its data is processed before the next arrival (C8)."""


def closed_tour(order: Sequence[int] | np.ndarray) -> np.ndarray:
    """Node sequence origin -> order -> origin."""
    return np.concatenate([[ORIGIN], np.asarray(order, dtype=np.int64), [ORIGIN]]).astype(np.int64)


def leg_terms(problem: Problem, order: Sequence[int] | np.ndarray) -> LegTerms:
    """Distances and the times of Eqs. 8 and 24 for every leg of the closed tour."""
    nodes = closed_tour(order)
    p = problem.positions()
    step = p[nodes[1:]] - p[nodes[:-1]]
    dist = np.hypot(step[:, 0], step[:, 1])
    t_next = dist / problem.speed_mps
    t_q = problem.processing_s()[nodes[:-1]]
    return LegTerms(nodes, dist, t_next, t_q, np.maximum(t_q - t_next, 0.0))


def fitness(problem: Problem, order: Sequence[int] | np.ndarray) -> float:
    """F = theta*D_total + rho*sum|t_next - t_q| over the closed tour (Eqs. 24-26)."""
    legs = leg_terms(problem, order)
    delta_t = np.abs(legs.t_next_s - legs.t_q_s).sum()
    return float(problem.theta * legs.distance_m.sum() + problem.rho * delta_t)


def tour_cost(costs: np.ndarray, order: Sequence[int] | np.ndarray) -> float:
    """F of an order from a precomputed arc-cost matrix (equal to `fitness`)."""
    nodes = closed_tour(order)
    return float(costs[nodes[:-1], nodes[1:]].sum())


def tour_distance(distances: np.ndarray, order: Sequence[int] | np.ndarray) -> float:
    """Closed-tour length from origin back to origin."""
    nodes = closed_tour(order)
    return float(distances[nodes[:-1], nodes[1:]].sum())
