"""Everything a vehicle runs on the bus: its compute node, its policy agent, its token.

The same bundle serves an in-process run (one zenoh session per vehicle inside `swarmctl
run`) and a vehicle process (`python -m vehicles_sim.node`), so both take one code path.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property

import zenoh

from policies.models import SplitModel, build_model
from policies.policy import Policy
from vehicles_sim.bus.liveliness import declare_alive
from vehicles_sim.bus.policy_msg import PolicySlot
from vehicles_sim.compute.actor_weights import policy_from_weights
from vehicles_sim.compute.compute_node import ComputeNode
from vehicles_sim.compute.policy_agent import PolicyAgent

BUILTIN_VERSION = 0
"""Version of the policy a run starts with (the leader's greedy or oracle); pushes count up."""


@dataclass(frozen=True)
class DnnSpec:
    """What every vehicle of a run must agree on: the run, the swarm's size, the task model."""

    run: str
    n_uavs: int
    model: str = "yolov5s"
    input_size: int = 320
    seed: int = 0
    """Seeds the model's weights: every vehicle holds the same network."""

    @cached_property
    def shapes(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """The policy interface (observation, action) of this swarm: what a push must match."""
        from policies.env import EnvConfig, SwarmEnv
        from policies.system_model import SystemConfig

        env = SwarmEnv(EnvConfig(system=SystemConfig(n_uavs=self.n_uavs),
                                 models=((self.model, self.input_size),)))
        return (env.obs_dim,), (env.n_actions,)

    def build_model(self) -> SplitModel:
        return build_model(self.model, self.input_size, self.seed)


class VehicleCompute:
    """Compute node + policy agent + liveliness token of vehicle `vehicle` (0 = leader).

    Followers hold the swarm's policy too (verified and acked like the leader's) but do
    not decide; `policy_agent=False` leaves the leader's agent to the decision maker,
    which decides from that agent's slot.

    The token is declared last, so a leader that sees it also finds the vehicle's
    subscriptions (the leader still waits for its publishers to match before it sends).
    """

    def __init__(self, session: zenoh.Session, spec: DnnSpec, vehicle: int,
                 models: Mapping[str, SplitModel], key: bytes | None,
                 policy_agent: bool = True):
        self.slot: PolicySlot[Policy | None] = PolicySlot(BUILTIN_VERSION, None)
        self.node = ComputeNode(session, spec.run, vehicle, models)
        self.agent = (PolicyAgent(session, spec.run, vehicle, self.slot, key, *spec.shapes,
                                  build=policy_from_weights) if policy_agent else None)
        self._token = declare_alive(session, spec.run, vehicle)

    def close(self) -> None:
        self._token.undeclare()
        if self.agent is not None:
            self.agent.close()
        self.node.close()
