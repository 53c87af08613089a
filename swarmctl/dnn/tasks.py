"""The leader's task stream along the flown route, made exactly as the environment makes it.

`policies.env.SwarmEnv` holds the swarm the policy was trained on (formation, links, queues,
memory, energy); here it is built on the planned route, and at each target the leader
reaches, the env is placed at the start of that target's leg and issues the tasks of the
data collected there (`SwarmState.new_task`: task type, size, deadline, the decision state),
one per synchronisation cycle, each applied with `SwarmState.advance` once it is decided. So
the policy sees the observations (Eq. 32) it was trained on, and the modelled latency,
energy and utility of every task come from the same `execute` the env scores with.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection, Mapping

import numpy as np

from policies.env import Assignment, DecisionState, EnvConfig, Outcome, SwarmEnv, execute
from policies.env.assignment import LEADER
from policies.system_model import SystemConfig
from swarmctl.mission.route import Route


@dataclasses.dataclass(frozen=True)
class Task:
    """One task as the leader decides it: its state and every agent's observation."""

    target: str
    index: int
    """Position of the task in the run's stream (seeds its input tensor)."""
    decision: DecisionState
    observations: dict[str, np.ndarray]


class TaskStream:
    """Tasks at each target of `route` for a swarm of `n_uavs` flying at `speed_mps`."""

    def __init__(self, route: Route, n_uavs: int, speed_mps: float, model: str,
                 input_size: int, seed: int = 0):
        config = EnvConfig(system=SystemConfig(n_uavs=n_uavs, speed_mps=speed_mps),
                           models=((model, input_size),))
        points = [(s.east_m, s.north_m, s.task_gb) for s in route.stops]
        self.env = SwarmEnv(config, route=points)
        self.env.reset(seed=seed)
        self._targets = {s.id: i for i, s in enumerate(route.stops)}
        self._issued = 0
        self._last_completed = 0

    @property
    def n_blocks(self) -> int:
        return self.env.decision.n_blocks

    def at_target(self, target: str, count: int) -> list[Task]:
        """`count` tasks of target `target`'s data, decided one after the other."""
        swarm = self.env.swarm
        assert swarm is not None
        swarm.leg, swarm.progress_m = self._targets[target], 0.0
        return [self._next(target) for _ in range(count)]

    def _next(self, target: str) -> Task:
        swarm = self.env.swarm
        assert swarm is not None
        swarm.new_task()
        # The env's Eq. 32 observation of the task just issued; the env exposes it only
        # from reset() and step(), which would also issue or score a task of its own.
        obs = self.env._observations(self._last_completed)
        self._issued += 1
        return Task(target, self._issued - 1, swarm.decision, obs)

    def decide(self, task: Task, actions: Mapping[str, int], dead: Collection[int]) -> Assignment:
        """The pipeline the joint action asks for, with every agent in `dead` sat out."""
        joint = [0 if i in dead else int(actions.get(a, 0))
                 for i, a in enumerate(self.env.possible_agents)]
        return Assignment.from_actions(joint, task.decision.n_blocks)

    def without(self, task: Task, dead: Collection[int]) -> DecisionState:
        """The task's state with the UAVs in `dead` unable to take a stage (no free memory,
        so C3 fails for them): what the exact-state policies re-plan in."""
        free = task.decision.free_memory_bytes.copy()
        free[list(dead)] = 0.0
        return dataclasses.replace(task.decision, free_memory_bytes=free)

    def best_single(self, state: DecisionState, alive: Collection[int]) -> Assignment | None:
        """The whole task on the live follower that scores best (None: no follower left)."""
        options = [Assignment((u,), (state.n_blocks,)) for u in sorted(alive) if u != LEADER]
        if not options:
            return None
        return max(options, key=lambda a: execute(state, a).utility)

    def score(self, state: DecisionState, assignment: Assignment) -> Outcome:
        """The modelled outcome (Eqs. 9-22) of running `assignment` in `state`."""
        return execute(state, assignment)

    def apply(self, outcome: Outcome) -> None:
        """Advance the swarm by one cycle with the decided task's outcome."""
        swarm = self.env.swarm
        assert swarm is not None
        swarm.advance(outcome)
        self._last_completed = outcome.executed.l_completed
