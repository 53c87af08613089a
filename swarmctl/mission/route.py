"""The planner's output as plain data: what the mission builder flies, the environment replays."""

from __future__ import annotations

from dataclasses import dataclass

ORIGIN_ID = "origin"
"""Name of home (the mission origin) in legs; never a target id in `Route.sequence`."""


@dataclass(frozen=True)
class Stop:
    """One target in visiting order, in the local east/north frame of the mission origin."""

    id: str
    east_m: float
    north_m: float
    task_gb: float
    hover_s: float
    """Time the swarm hovers here so the data is processed before the next target (C8 slack)."""


@dataclass(frozen=True)
class Leg:
    """Flight from one stop (or the origin) to the next, with the times of Eqs. 24 and 8."""

    from_id: str
    to_id: str
    distance_m: float
    t_next_s: float
    """D / nu for this leg (Eq. 8)."""
    t_q_s: float
    """Processing time L_q / upsilon_q of the data collected at `from_id` (Eq. 24); 0 at origin."""


@dataclass(frozen=True)
class Route:
    """A closed tour origin -> stops -> origin, with its fitness F (Eq. 25)."""

    mission: str
    method: str
    seed: int
    stops: tuple[Stop, ...]
    legs: tuple[Leg, ...]
    cost: float
    distance_m: float

    @property
    def sequence(self) -> tuple[str, ...]:
        return tuple(s.id for s in self.stops)
