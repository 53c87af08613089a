"""The runners as real processes: `swarmctl sim` (N in one) and `python -m vehicles_sim`."""

from __future__ import annotations

import json
import selectors
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.conftest import free_udp_port, free_udp_port_block

SWARMCTL = str(Path(sys.executable).with_name("swarmctl"))


def heartbeats(sock: socket.socket, seconds: float, want: set[int]) -> set[int]:
    """Sysids heard in HEARTBEATs within `seconds` (returns early once all of `want` are)."""
    parser, sysids = mavlink.MAVLink(None), set()
    end = time.monotonic() + seconds
    while time.monotonic() < end and not want <= sysids:
        try:
            data = sock.recv(4096)
        except TimeoutError:
            continue
        sysids |= {
            m.get_srcSystem()
            for m in parser.parse_buffer(data) or []
            if m.get_type() == "HEARTBEAT"
        }
    return sysids


def listener(port: int) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(0.2)
    return sock


@pytest.mark.slow
def test_swarmctl_sim_runs_n_vehicles_until_sigterm():
    gcs_port = free_udp_port()
    with listener(gcs_port) as gcs:
        proc = subprocess.Popen(
            [
                SWARMCTL,
                "sim",
                "--vehicles",
                "3",
                "--speedup",
                "10",
                "--listen-port",
                str(free_udp_port_block(3)),
                "--offboard-port",
                str(free_udp_port_block(3)),
                "--gcs-port",
                str(gcs_port),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            assert heartbeats(gcs, 5.0, {1, 2, 3}) == {1, 2, 3}
        finally:
            proc.send_signal(signal.SIGTERM)
            out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert "3 simulated vehicles" in err and "flown" in err


def test_python_m_vehicles_sim_runs_one_vehicle_with_its_index():
    offboard = free_udp_port_block(3)
    with listener(offboard + 2) as own:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "vehicles_sim",
                "--index",
                "2",
                "--listen-port",
                "0",
                "--offboard-port",
                str(offboard),
                "--gcs-port",
                "0",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            assert heartbeats(own, 5.0, {3}) == {3}
        finally:
            proc.send_signal(signal.SIGINT)
            proc.communicate(timeout=10)
    assert proc.returncode == 0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--speedup", "500"], "speedup must be in [1, 200]"),
        (["--home", "47.3"], "--home wants LAT,LON"),
        (["--param", "FENCE_ENABLE=2"], "FENCE_ENABLE=2 is outside"),
        (["--param", "NOPE=1"], "NAME one of"),
        (["--vehicles", "300"], "at most 250 vehicles"),
    ],
)
def test_bad_sim_options_exit_2_with_one_line(args, message):
    done = subprocess.run([SWARMCTL, "sim", *args], capture_output=True, text=True, timeout=30)
    assert done.returncode == 2
    assert message in done.stderr and "Traceback" not in done.stderr


def test_a_port_in_use_is_a_user_error():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        done = subprocess.run(
            [
                SWARMCTL,
                "sim",
                "--listen-port",
                str(port),
                "--gcs-port",
                "0",
                "--offboard-port",
                "0",
            ],
            capture_output=True,
            text=True,
            timeout=30,
        )
    assert done.returncode == 2
    assert "cannot open a vehicle's UDP port" in done.stderr


def read_line(proc: subprocess.Popen[str], seconds: float) -> str:
    """The process's next stdout line, or "" when none comes within `seconds`."""
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        return proc.stdout.readline() if sel.select(seconds) else ""


def test_sim_json_names_the_ports_it_listens_on_then_what_was_flown():
    listen, gcs_port = free_udp_port_block(2), free_udp_port()
    with listener(gcs_port) as gcs:
        proc = subprocess.Popen(
            [SWARMCTL, "sim", "--vehicles", "2", "--json", "--listen-port", str(listen),
             "--offboard-port", "0", "--gcs-port", str(gcs_port)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            ready = json.loads(read_line(proc, 10.0))
            assert heartbeats(gcs, 5.0, {1, 2}) == {1, 2}
        finally:
            proc.send_signal(signal.SIGTERM)
        stopped = json.loads(read_line(proc, 10.0))
        rest, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert ready["event"] == "ready"
    assert [(v["sysid"], v["listen"], v["sends_to"]) for v in ready["vehicles"]] == [
        (i + 1, f"127.0.0.1:{listen + i}", [f"127.0.0.1:{gcs_port}"]) for i in range(2)]
    assert stopped["event"] == "stopped" and not stopped["signed"]
    assert [v["sysid"] for v in stopped["vehicles"]] == [1, 2]
    assert {v["mode"] for v in stopped["vehicles"]} == {"STABILIZE"}
    assert rest == "" and "flown" not in err  # stdout holds only the two objects
