"""`swarmctl node` processes on a `swarmctl router`, flown by `swarmctl run --nodes`."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from swarmctl.dnn.nodes import announced
from tests.dnn_helpers import DEMO
from vehicles_sim.bus import keys
from vehicles_sim.bus.config import client_config, free_tcp_endpoint, router_config
from vehicles_sim.bus.nodes import (
    DnnJoin,
    JoinReply,
    JoinRequest,
    decode_join_reply,
    encode_message,
    join_key,
    parse_address,
)
from vehicles_sim.bus.session import open_session
from vehicles_sim.node_host import NodeConfig, NodeHost


@pytest.fixture
def router() -> Iterator[str]:
    endpoint = free_tcp_endpoint()
    proc = subprocess.Popen([sys.executable, "-m", "swarmctl", "router", "--listen", endpoint],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        assert "listening on " + endpoint in proc.stdout.readline()
        yield endpoint
    finally:
        proc.terminate()
        proc.wait(10)
        proc.stdout.close()


def _node(router: str, ids: str, log: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "swarmctl", "node", "--connect", router, "--ids", ids,
         "--mavlink-listen", "127.0.0.1:0", *extra],
        stdout=subprocess.PIPE, stderr=log.open("w"), text=True)


def _ready(proc: subprocess.Popen[str]) -> list[str]:
    """The node's lines up to `ready` (one per vehicle)."""
    assert proc.stdout is not None
    lines = []
    while not (line := proc.stdout.readline()).startswith("ready"):
        assert line, f"node exited with {proc.wait()} before it was ready"
        lines.append(line)
    return lines


def _stop(proc: subprocess.Popen[str], sig: signal.Signals) -> tuple[int, str]:
    proc.send_signal(sig)
    try:
        code = proc.wait(20)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise
    assert proc.stdout is not None
    rest = proc.stdout.read()
    proc.stdout.close()
    return code, rest


def _heartbeats(sock: socket.socket, sysids: set[int], timeout_s: float) -> dict[int, tuple]:
    """The source address of each sysid's first heartbeat on `sock`."""
    parser = mavlink.MAVLink(None)
    seen: dict[int, tuple] = {}
    deadline = time.monotonic() + timeout_s
    sock.settimeout(0.5)
    while set(seen) != sysids and time.monotonic() < deadline:
        try:
            data, addr = sock.recvfrom(4096)
        except TimeoutError:
            continue
        for msg in parser.parse_buffer(data) or []:
            if msg.get_type() == "HEARTBEAT":
                seen.setdefault(msg.get_srcSystem(), addr)
    return seen


def _join(session: object, vehicle: int, run: str, vehicles: int = 2,
          model: str = "yolov5s", size: int = 320) -> JoinReply:
    request = JoinRequest(run=run, vehicles=vehicles, mavlink=("127.0.0.1:9",),
                          dnn=DnnJoin(model=model, input_size=size))
    replies = [r.ok for r in session.get(join_key(vehicle), payload=encode_message(request),
                                         timeout=10)]
    assert len(replies) == 1 and replies[0] is not None
    return decode_join_reply(replies[0].payload.to_bytes())


def _runs(session: object) -> dict[int, str | None]:
    return {i: a.run for i, (a,) in announced(session).items()}


def test_a_node_serves_one_run_at_a_time_and_leaves_it_when_its_controller_goes() -> None:
    endpoint = free_tcp_endpoint()
    router = open_session(router_config(endpoint))
    host = NodeHost(NodeConfig(ids=(0, 1), router=endpoint, listen=("127.0.0.1", 0), gcs=None,
                               models=(("yolov5s", 320),))).start()
    session = open_session(client_config(endpoint))
    try:
        assert _join(session, 1, "run-a") == JoinReply(
            ok=False, error="the controller of run run-a is not on the bus")
        token = session.liveliness().declare_token(keys.controller("run-a"))
        assert _join(session, 1, "run-a", size=640).error == (
            "vehicle 1 holds yolov5s@320, not yolov5s@640")
        assert _join(session, 1, "run-a", vehicles=1).error == (
            "vehicle 1 is not in a swarm of 1")
        assert _join(session, 1, "run-a").ok and _join(session, 1, "run-a").ok  # idempotent
        assert _join(session, 1, "run-b").error == "vehicle 1 is flying run run-a"
        assert _runs(session) == {0: None, 1: "run-a"}
        token.undeclare()
        deadline = time.monotonic() + 10
        while _runs(session)[1] is not None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _runs(session) == {0: None, 1: None}
    finally:
        session.close()
        host.close()
        router.close()


def test_nodes_announce_their_vehicles_and_stop_cleanly_on_sigterm_and_sigint(
        router: str, tmp_path: Path) -> None:
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs_at = f"127.0.0.1:{gcs.getsockname()[1]}"
    nodes = [_node(router, "0-1", tmp_path / "a.log", "--gcs", gcs_at),
             _node(router, "3", tmp_path / "b.log", "--gcs", gcs_at)]
    session = open_session(client_config(router))
    try:
        assert [len(_ready(p)) for p in nodes] == [2, 1]
        found = {i: a for i, (a,) in announced(session).items()}
        assert sorted(found) == [0, 1, 3]
        assert [found[i].sysid for i in (0, 1, 3)] == [1, 2, 4]
        assert all(a.models == ("yolov5s@320",) and a.run is None and a.policy_version == 0
                   and a.speedup == 50 for a in found.values())
        # Each vehicle sends from the address it announced, to the --gcs ground station.
        sources = _heartbeats(gcs, {1, 2, 4}, timeout_s=10)
        assert sources == {a.sysid: parse_address(a.mavlink, "mavlink") for a in found.values()}
        assert [_stop(nodes[0], signal.SIGTERM), _stop(nodes[1], signal.SIGINT)] == [
            (0, "vehicles stopped\n")] * 2
        assert announced(session) == {}
    finally:
        session.close()
        gcs.close()
        for proc in nodes:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


@pytest.mark.slow
def test_run_nodes_names_missing_vehicles_then_flies_the_demo_on_two_node_processes(
        router: str, tmp_path: Path) -> None:
    logs = [tmp_path / "a.log", tmp_path / "b.log"]
    fast = ("--speedup", "100")  # the nodes' clock and the run's agree
    nodes = [_node(router, "0-1", logs[0], "--gcs", "off", *fast)]
    try:
        _ready(nodes[0])
        missing, beside = (subprocess.Popen(
            [sys.executable, "-m", "swarmctl", "run", str(DEMO), "--connect", router, *flags,
             "--out", str(tmp_path / name)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            text=True) for name, flags in (("missing", ("--nodes", "--nodes-timeout", "2")),
                                           ("beside", ("--attach",))))
        t0 = time.monotonic()
        _, missing_err = missing.communicate(timeout=120)
        assert missing.returncode == 2, missing_err[-2000:]
        assert "vehicles 2, 3 are not on the bus after 2 s (announced: 0, 1)" in " ".join(
            missing_err.split())
        assert time.monotonic() - t0 < 30
        # A run that would start compute nodes of its own beside the nodes' is refused.
        _, beside_err = beside.communicate(timeout=120)
        assert beside.returncode == 2, beside_err[-2000:]
        assert "vehicles 0, 1 are `swarmctl node` vehicles on this bus" in " ".join(
            beside_err.split())

        nodes.append(_node(router, "2-3", logs[1], "--gcs", "off", *fast))
        done = subprocess.run([sys.executable, "-m", "swarmctl", "run", str(DEMO), "--connect",
                               router, "--nodes", *fast, "--out", str(tmp_path / "out")],
                              capture_output=True, text=True, timeout=240)
        assert done.returncode == 0, done.stderr[-2000:] + done.stdout[-2000:]
        report = json.loads((tmp_path / "out" / "report.json").read_text())
        assert {v["status"] for v in report["vehicles"].values()} == {"completed"}
        dnn = report["dnn"]
        assert dnn["tasks"] == 12 and dnn["completed"] == 12 and dnn["lost"] == 0
        assert {u for r in dnn["per_task"] for u in r["ran"]["uavs"]} > {0}
        assert [_stop(p, signal.SIGTERM)[0] for p in nodes] == [0, 0]
        # Each vehicle joined this run once and left it when the controller went.
        for ids, log in zip(((0, 1), (2, 3)), logs, strict=True):
            text = log.read_text()
            for i in ids:
                assert text.count(f"vehicle {i}: joined run {dnn['run']}") == 1
                assert text.count(f"vehicle {i}: left run {dnn['run']}") == 1
    finally:
        for proc in nodes:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
