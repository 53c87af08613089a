"""The bus over real zenoh between real OS processes on loopback (multicast scouting off)."""

from __future__ import annotations

import logging
import os
import queue
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass

import pytest
import torch
import zenoh

from vehicles_sim.bus import keys
from vehicles_sim.bus.codec import TensorFrame, decode_tensors, encode_tensors
from vehicles_sim.bus.config import (
    ShmSettings,
    client_config,
    free_tcp_endpoint,
    peer_config,
    to_zenoh,
)
from vehicles_sim.bus.liveliness import VehicleWatcher, declare_alive
from vehicles_sim.bus.session import (
    declare_publisher,
    declare_subscriber,
    open_session,
    wait_matched,
)
from vehicles_sim.bus.shm import ShmTensorEncoder

RUN = "bus-test"
pytestmark = pytest.mark.filterwarnings("ignore:The given buffer is not writable")

# A follower stand-in: decodes every tensor frame it gets, encodes it again and sends it to
# the leader's result key; it holds its liveliness token until it is killed.
_ECHO = textwrap.dedent("""
    import sys, threading
    from vehicles_sim.bus import keys
    from vehicles_sim.bus.codec import decode_tensors, encode_tensors
    from vehicles_sim.bus.config import peer_config
    from vehicles_sim.bus.keys import Kind
    from vehicles_sim.bus.liveliness import declare_alive
    from vehicles_sim.bus.session import declare_publisher, declare_subscriber, open_session

    run, me, listen, connect = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
    session = open_session(peer_config(listen, [connect]))
    out = declare_publisher(session, keys.result(run, 0), Kind.RESULT)
    def echo(sample):
        frame = decode_tensors(sample.payload.to_bytes())
        via = b"shm" if sample.payload.as_shm() is not None else b"net"
        out.put(encode_tensors(frame), attachment=via)

    sub = declare_subscriber(session, keys.tensor(run, me), echo)
    token = declare_alive(session, run, me)
    print("ready", flush=True)
    threading.Event().wait()
""")


def _spawn_vehicles(ids: list[int], connect: str) -> list[subprocess.Popen[str]]:
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _ECHO, RUN, str(me), free_tcp_endpoint(), connect],
            stdout=subprocess.PIPE,
            text=True,
        )
        for me in ids
    ]
    for proc in procs:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    return procs


def _kill(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait(5)
    if proc.stdout:
        proc.stdout.close()


@dataclass
class Peer:
    session: zenoh.Session
    endpoint: str


@pytest.fixture()
def leader() -> Peer:
    listen = free_tcp_endpoint()
    peer = Peer(open_session(peer_config(listen)), listen)
    yield peer
    peer.session.close()


def _results(session: zenoh.Session) -> tuple[queue.Queue[zenoh.Sample], zenoh.Subscriber]:
    got: queue.Queue[zenoh.Sample] = queue.Queue()
    return got, declare_subscriber(session, keys.result(RUN, 0), got.put)


def _send_until_answered(send, got: queue.Queue[zenoh.Sample], tries: int = 20) -> zenoh.Sample:
    """Subscriptions propagate a moment after the peer is alive: re-send until answered."""
    for _ in range(tries):
        send()
        try:
            return got.get(timeout=0.5)
        except queue.Empty:
            continue
    raise AssertionError("no answer from the vehicle process")


def test_config_dicts_keep_multicast_off_and_loopback_endpoints() -> None:
    ep = free_tcp_endpoint()
    for cfg in (peer_config(ep, [free_tcp_endpoint(), ep]), client_config(ep)):
        assert cfg["scouting"]["multicast"]["enabled"] is False
        assert all(
            e.startswith("tcp/127.0.0.1:")
            for e in cfg["listen"]["endpoints"] + cfg["connect"]["endpoints"]
        )
    assert ep not in peer_config(ep, [ep])["connect"]["endpoints"]
    zcfg = to_zenoh(peer_config(ep, shm=ShmSettings(pool_bytes=32 << 20)))
    assert '"enabled":false' in zcfg.get_json("scouting/multicast")
    assert '"pool_size":33554432' in zcfg.get_json("transport/shared_memory")
    with pytest.raises(ValueError, match="tcp/HOST:PORT"):
        peer_config("udp/127.0.0.1:7447")
    with pytest.raises(ValueError, match="outside 1..65535"):
        client_config("tcp/127.0.0.1:70000")


@pytest.mark.parametrize("shm", [True, False], ids=["shm", "bytes"])
def test_tensor_frames_cross_two_processes_bit_identical(leader: Peer, shm: bool) -> None:
    (proc,) = _spawn_vehicles([1], leader.endpoint)
    try:
        got, _sub = _results(leader.session)
        pub = declare_publisher(leader.session, keys.tensor(RUN, 1), keys.Kind.TENSOR)
        g = torch.Generator().manual_seed(3)
        frame = TensorFrame(
            "q0-t1",
            2,
            "after-4",
            {
                "x": torch.randn(1, 64, 80, 80, generator=g),  # 1.6 MB: above the SHM threshold
                "skip": torch.randint(0, 255, (1, 32, 40, 40), generator=g, dtype=torch.uint8),
            },
        )
        sent = encode_tensors(frame)
        encoder = ShmTensorEncoder()
        answer = _send_until_answered(lambda: pub.put(encoder.encode(frame) if shm else sent), got)
        payload = answer.payload.to_bytes()
        assert payload == sent
        if shm:  # the follower got a shared-memory buffer, not bytes over the socket
            assert answer.attachment.to_bytes() == b"shm"
        back = decode_tensors(payload)
        assert (back.task, back.stage, back.cut) == ("q0-t1", 2, "after-4")
        assert all(torch.equal(back.tensors[k], v) for k, v in frame.tensors.items())
        assert encoder.fallbacks == 0
    finally:
        _kill(proc)


def test_sigkilled_vehicle_is_noticed_within_one_second(leader: Peer) -> None:
    joins, leaves = [], queue.Queue()
    watcher = VehicleWatcher(leader.session, RUN, on_join=joins.append, on_leave=leaves.put)
    procs = _spawn_vehicles([1, 2], leader.endpoint)
    try:
        assert watcher.wait_for(lambda alive: alive == {1, 2}, timeout=10)
        assert sorted(joins) == [1, 2]
        killed_at = time.monotonic()
        os.kill(procs[1].pid, signal.SIGKILL)
        assert leaves.get(timeout=1.0) == 2
        assert time.monotonic() - killed_at < 1.0
        assert watcher.alive == {1}
        assert watcher.callback.failures == 0
    finally:
        for p in procs:
            _kill(p)
        watcher.close()


def test_wait_matched_holds_a_put_until_another_process_subscribes(leader: Peer) -> None:
    pub = declare_publisher(leader.session, keys.tensor(RUN, 7), keys.Kind.TENSOR)
    t0 = time.monotonic()
    assert not wait_matched([pub], 0.2)
    assert time.monotonic() - t0 >= 0.2
    procs = _spawn_vehicles([7], leader.endpoint)
    try:
        assert wait_matched([pub], 10.0)
    finally:
        _kill(procs[0])
        pub.undeclare()


def test_watcher_started_late_sees_vehicles_already_alive(leader: Peer) -> None:
    token = declare_alive(leader.session, RUN, 5)
    other = open_session(peer_config(free_tcp_endpoint(), [leader.endpoint]))
    try:
        watcher = VehicleWatcher(other, RUN)
        assert watcher.wait_for(lambda alive: 5 in alive, timeout=5)
        token.undeclare()
        assert watcher.wait_for(lambda alive: 5 not in alive, timeout=1)
        watcher.close()
    finally:
        other.close()


def test_callback_exceptions_are_logged_not_swallowed(
    leader: Peer, caplog: pytest.LogCaptureFixture
) -> None:
    got: queue.Queue[bytes] = queue.Queue()

    def handler(sample: zenoh.Sample) -> None:
        got.put(sample.payload.to_bytes())
        raise RuntimeError("compute node broke")

    sub = declare_subscriber(leader.session, "swarm/bus-test/probe", handler)
    with caplog.at_level(logging.ERROR, logger="vehicles_sim.bus.session"):
        leader.session.put("swarm/bus-test/probe", b"1")
        assert got.get(timeout=2) == b"1"
        deadline = time.monotonic() + 2
        while not caplog.records and time.monotonic() < deadline:
            time.sleep(0.01)
    assert "callback for swarm/bus-test/probe failed" in caplog.text
    assert "compute node broke" in caplog.text
    sub.undeclare()


def test_router_from_the_cli_carries_pub_sub_and_liveliness_between_two_clients() -> None:
    endpoint = free_tcp_endpoint()
    # Started with SIGINT ignored, as a non-interactive shell starts a background job: Ctrl-C
    # must still stop it (Python installs no KeyboardInterrupt for an inherited SIG_IGN).
    router = subprocess.Popen(
        [sys.executable, "-m", "swarmctl", "router", "--listen", endpoint],
        stdout=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    try:
        assert router.stdout is not None
        assert "listening on " + endpoint in router.stdout.readline()
        a, b = open_session(client_config(endpoint)), open_session(client_config(endpoint))
        try:
            watcher = VehicleWatcher(b, RUN)
            got, _sub = _results(b)
            token = declare_alive(a, RUN, 3)
            assert watcher.wait_for(lambda alive: alive == {3}, timeout=5)
            pub = declare_publisher(a, keys.result(RUN, 0), keys.Kind.RESULT)
            answer = _send_until_answered(lambda: pub.put(b"through the router"), got)
            assert answer.payload.to_bytes() == b"through the router"
            token.undeclare()
            assert watcher.wait_for(lambda alive: not alive, timeout=2)
        finally:
            a.close()
            b.close()
        router.send_signal(signal.SIGINT)
        assert router.wait(10) == 0
        assert "router stopped" in router.stdout.read()
    finally:
        _kill(router)


def test_router_refuses_a_bad_endpoint_with_exit_code_2() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "swarmctl", "router", "--listen", "tcp/x"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "not of the form tcp/HOST:PORT" in proc.stderr
