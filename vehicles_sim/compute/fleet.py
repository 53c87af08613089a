"""All of a swarm's vehicles on the bus inside one OS process (the in-process run).

Each vehicle gets its own peer session on its own loopback port, linked to the leader's
hub endpoint (or a client session of a router), so the bytes take the same path over
zenoh as between vehicle processes. They share one model instance: same seed, same
weights, and no N copies in memory.
"""

from __future__ import annotations

from vehicles_sim.bus.auth import BusCredentials
from vehicles_sim.bus.config import client_config, free_tcp_endpoint, peer_config
from vehicles_sim.bus.session import open_session
from vehicles_sim.compute.vehicle_compute import DnnSpec, VehicleCompute


class InProcessFleet:
    """Vehicles `vehicles` of `spec`'s swarm, each with compute node, policy agent, token.

    `policy_agents=False` for a vehicle whose policy lives elsewhere (the leader's, with
    the decision maker).
    """

    def __init__(self, spec: DnnSpec, vehicles: range | list[int], hub: str, key: bytes | None,
                 router: bool = False, leader_agent: bool = False,
                 auth: BusCredentials | None = None):
        model = spec.build_model()
        self.sessions, self.vehicles = [], []
        for v in vehicles:
            config = (client_config(hub, auth=auth) if router
                      else peer_config(free_tcp_endpoint(), [hub], auth=auth))
            session = open_session(config)
            self.sessions.append(session)
            self.vehicles.append(VehicleCompute(session, spec, v, {spec.model: model}, key,
                                                policy_agent=leader_agent or v != 0))

    def close(self) -> None:
        for vehicle in self.vehicles:
            vehicle.close()
        for session in self.sessions:
            session.close()
