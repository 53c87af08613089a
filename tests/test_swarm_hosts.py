"""Vehicles that listen on one address and send to another, and are told where to send."""

from __future__ import annotations

import socket
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicles_sim.swarm import Swarm, SwarmConfig


def _heartbeat_from(sock: socket.socket, timeout_s: float = 5.0) -> tuple[str, int] | None:
    """The address the first heartbeat on `sock` came from (None: none came)."""
    parser = mavlink.MAVLink(None)
    sock.settimeout(0.2)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            data, addr = sock.recvfrom(4096)
        except TimeoutError:
            continue
        if any(m.get_type() == "HEARTBEAT" for m in parser.parse_buffer(data) or []):
            return addr
    return None


def test_a_vehicle_listens_on_its_bind_host_and_sends_where_it_is_told() -> None:
    ground, joined = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    for sock in (ground, joined):
        sock.bind(("127.0.0.1", 0))
    config = SwarmConfig(vehicles=2, first_index=3, offboard_base_port=None,
                         gcs_port=ground.getsockname()[1], host="127.0.0.1",
                         bind_host="127.0.0.2", listen_base_port=0)
    assert config.destinations(4) == [("127.0.0.1", ground.getsockname()[1])]
    try:
        with Swarm(config) as swarm:
            assert [host for host, _ in swarm.addresses] == ["127.0.0.2"] * 2
            assert _heartbeat_from(ground) in swarm.addresses
            swarm.set_destinations(4, [joined.getsockname()])
            assert _heartbeat_from(joined) == swarm.addresses[1]
    finally:
        ground.close()
        joined.close()
