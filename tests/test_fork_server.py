"""The fork server of `swarmctl run --processes`: real vehicle processes forked from one
preloaded parent, on real MAVLink (UDP) and zenoh (TCP) on 127.0.0.1."""

from __future__ import annotations

import os
import signal
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh
from pymavlink.dialects.v20 import common as mavlink

from swarmctl.errors import UserError
from swarmctl.flight.processes import FleetLayout, VehicleProcesses, ready_timeout
from vehicles_sim.bus import keys
from vehicles_sim.bus.config import any_port_endpoint, free_tcp_endpoint, peer_config
from vehicles_sim.bus.session import open_session
from vehicles_sim.fork_server import SERVER_NAME


@pytest.fixture(scope="module")
def hub() -> Iterator[tuple[str, zenoh.Session]]:
    """The leader's peer session, as `swarmctl run` opens it, every vehicle's first link."""
    endpoint = free_tcp_endpoint()
    session = open_session(peer_config(endpoint))
    yield endpoint, session
    session.close()


def _layout(hub: str, vehicles: int) -> FleetLayout:
    return FleetLayout(run="forks-0001", vehicles=vehicles, home=(47.397742, 8.545594, 488.0),
                       spacing_m=5.0, speedup=50.0, hub=hub)


def _alive(session: zenoh.Session, run: str) -> set[str]:
    return {str(r.ok.key_expr) for r in session.liveliness().get(keys.alive_pattern(run),
                                                                  timeout=2.0) if r.ok}


def _heartbeat_from(port: int, sysid: int, timeout_s: float = 10.0) -> bool:
    """Listen where the controller would and wait for a HEARTBEAT of `sysid`."""
    parser = mavlink.MAVLink(None)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", port))
        sock.settimeout(0.5)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                data = sock.recv(4096)
            except TimeoutError:
                continue
            for msg in parser.parse_buffer(data) or []:
                if msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == sysid:
                    return True
    return False


def _rollup(pid: int) -> dict[str, int]:
    """/proc/PID/smaps_rollup, KiB by field."""
    lines = Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines()[1:]
    return {k: int(v.split()[0]) for k, v in (line.split(":", 1) for line in lines)}


def _gone(pid: int, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except FileNotFoundError:
            return True
        if state == "Z":
            return True
        time.sleep(0.1)
    return False


@pytest.mark.slow
def test_forked_vehicles_share_the_model_bind_os_picked_ports_stop_and_die_cleanly(
        hub: tuple[str, zenoh.Session]) -> None:
    """One fork server for every check: it is the slow part (torch and the model)."""
    endpoint, session = hub
    layout = _layout(endpoint, 2)
    with VehicleProcesses(layout) as procs:
        assert Path(f"/proc/{procs.server_pid}/comm").read_text().strip() == SERVER_NAME
        assert sorted(procs.addresses) == [0, 1]
        assert all(a.startswith("127.0.0.1:") for a in procs.addresses.values())
        assert procs.base_port is not None and procs.gcs_port == procs.base_port + 2
        assert len(_alive(session, layout.run)) == 2  # on the bus through port-0 listeners
        assert _heartbeat_from(procs.base_port + 1, sysid=2)  # told where to send, sends
        for pid in procs.pids.values():  # the heap torch and the weights fill, written
            rollup = _rollup(pid)           # by the fork server, is still shared with it
            assert rollup["Shared_Dirty"] > 100 << 10 > rollup["Private_Dirty"]

        procs.kill(1)  # the failover tests' crash
        assert procs.events.exited[1] == -signal.SIGKILL
        first = procs.addresses[0]
        procs.restart(1)
        assert procs.addresses[0] == first and 1 in procs.addresses
        assert _heartbeat_from(procs.base_port + 1, sysid=2)

        procs.close([0])
        assert procs.events.exited[0] == 0  # SIGTERM: a clean exit, never an abort
        vehicle, server = procs.pids[1], procs.server_pid
        assert server is not None
        os.kill(server, signal.SIGKILL)
        assert _gone(vehicle)  # the kernel's parent-death signal
    assert procs.server_pid is None and _gone(server)


def test_a_fleet_not_ready_in_time_is_refused_and_reaped() -> None:
    procs = VehicleProcesses(_layout(free_tcp_endpoint(), 2), ready_timeout_s=0.2)
    with pytest.raises(UserError, match=r"not ready after 0\.2 s \(--ready-timeout\)"):
        procs.__enter__()
    assert procs.server_pid is None  # closed on the way out


def test_the_default_ready_timeout_grows_with_the_swarm() -> None:
    assert ready_timeout(64) > ready_timeout(16) > ready_timeout(2) >= 60.0


def test_only_a_listener_may_leave_its_port_to_the_os() -> None:
    assert peer_config(any_port_endpoint())["listen"]["endpoints"] == ["tcp/127.0.0.1:0"]
    with pytest.raises(ValueError, match="outside 1..65535"):
        peer_config(free_tcp_endpoint(), ["tcp/127.0.0.1:0"])
