"""Two hosts for real: router and controller in one network namespace, the vehicle nodes in
another, joined by a veth pair, so MAVLink and zenoh cross a non-loopback link (issue 15).

Each namespace has only its end of the pair and `lo`, and no route beyond the pair's /30, so
nothing the test starts can leave them. Host B also gets a /dev/shm of its own: zenoh's
shared memory would otherwise carry the tensors between the hosts, which no two real hosts
share. Needs root and iproute2; skipped, saying why, where namespaces cannot be made.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.dnn_helpers import DEMO

pytestmark = pytest.mark.slow

PREFIX = "swarmctl-test-"
A_ADDR, B_ADDR = "10.251.0.1", "10.251.0.2"
"""The pair's /30: the namespaces are private, so parallel runs may use the same one."""
ROUTER = f"tcp/{A_ADDR}:7447"
SPEEDUP = ("--speedup", "100")
PRIVATE_SHM = 'mount -t tmpfs -o size=256m,mode=1777 tmpfs /dev/shm && exec "$@"'
"""`ip netns exec` runs its command in a mount namespace of its own, so this tmpfs is seen
by host B's processes only."""


@dataclass(frozen=True)
class Hosts:
    a: str
    b: str

    def on_a(self, *argv: str) -> list[str]:
        return ["ip", "netns", "exec", self.a, *argv]

    def on_b(self, *argv: str) -> list[str]:
        return ["ip", "netns", "exec", self.b, "sh", "-c", PRIVATE_SHM, "sh", *argv]


def _ip(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *argv], capture_output=True, text=True, timeout=10)


def _remove_stale_namespaces() -> None:
    """Namespaces of earlier runs whose process is gone (a killed pytest has no finally)."""
    for line in _ip("netns", "list").stdout.splitlines():
        name = line.split()[0] if line.strip() else ""
        pid = name.removeprefix(PREFIX).split("-")[0]
        if name.startswith(PREFIX) and pid.isdigit() and not Path(f"/proc/{pid}").exists():
            _ip("netns", "del", name)


@pytest.fixture
def hosts() -> Iterator[Hosts]:
    if shutil.which("ip") is None:
        pytest.skip("two-host test: iproute2's `ip` is not installed")
    if os.geteuid() != 0:
        pytest.skip("two-host test: creating network namespaces needs root")
    _remove_stale_namespaces()
    h = Hosts(f"{PREFIX}{os.getpid()}-a", f"{PREFIX}{os.getpid()}-b")
    made: list[str] = []
    try:
        for ns in (h.a, h.b):
            done = _ip("netns", "add", ns)
            if done.returncode:
                pytest.skip(f"two-host test: `ip netns add` failed: {done.stderr.strip()}")
            made.append(ns)
        steps = [("-n", h.a, "link", "add", "veth0", "type", "veth", "peer", "name", "veth0",
                  "netns", h.b)]
        for ns, addr in ((h.a, A_ADDR), (h.b, B_ADDR)):
            steps += [("-n", ns, "addr", "add", f"{addr}/30", "dev", "veth0"),
                      ("-n", ns, "link", "set", "veth0", "up"),
                      ("-n", ns, "link", "set", "lo", "up")]
        steps.append(("netns", "exec", h.b, "sh", "-c", "mount -t tmpfs tmpfs /dev/shm"))
        for step in steps:
            done = _ip(*step)
            if done.returncode:
                pytest.skip(f"two-host test: `ip {' '.join(step)}` failed: "
                            f"{done.stderr.strip()}")
        yield h
    finally:
        for ns in made:  # the veth pair goes with them
            _ip("netns", "del", ns)


class Lines:
    """A process's stdout, read on a thread, so a wait for a line can time out."""

    def __init__(self, proc: subprocess.Popen[str]):
        self.proc = proc
        self.seen: list[str] = []
        self._queue: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._queue.put(line)
        self._queue.put(None)

    def wait_for(self, text: str, timeout_s: float) -> str:
        """The first line from now on that contains `text`."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            with contextlib.suppress(queue.Empty):
                line = self._queue.get(timeout=left)
                assert line is not None, f"exited with {self.proc.wait()} before {text!r}:\n" \
                    + "".join(self.seen[-20:])
                self.seen.append(line)
                if text in line:
                    return line
        raise AssertionError(f"no {text!r} within {timeout_s:g} s:\n" + "".join(self.seen[-20:]))


def _start(argv: list[str], log: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=log.open("w"), text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})


def _swarmctl(*argv: str) -> list[str]:
    return [sys.executable, "-m", "swarmctl", *argv]


def _received_bytes(ns: str) -> int:
    return int(subprocess.run(["ip", "netns", "exec", ns, "cat",
                               "/sys/class/net/veth0/statistics/rx_bytes"],
                              capture_output=True, text=True, timeout=10, check=True).stdout)


def _sockets(ns: str) -> list[str]:
    """Local address:port of every TCP and UDP socket in namespace `ns`."""
    out = subprocess.run(["ip", "netns", "exec", ns, "ss", "-Htuan"], capture_output=True,
                         text=True, timeout=10, check=True).stdout
    return [line.split()[4] for line in out.splitlines() if line.strip()]


def test_demo_flies_across_two_hosts_and_a_killed_node_costs_no_task(
        hosts: Hosts, tmp_path: Path) -> None:
    procs: list[subprocess.Popen[str]] = []
    try:
        router = _start(hosts.on_a(*_swarmctl("router", "--listen", ROUTER)),
                        tmp_path / "router.log")
        procs.append(router)
        Lines(router).wait_for("listening on " + ROUTER, 30)
        nodes = []
        for ids in ("0-1", "2-3"):
            node = _start(hosts.on_b(*_swarmctl(
                "node", "--connect", ROUTER, "--ids", ids, "--mavlink-listen", f"{B_ADDR}:0",
                "--gcs", "off", *SPEEDUP)), tmp_path / f"node-{ids}.log")
            procs.append(node)
            nodes.append((node, Lines(node)))
        for _, lines in nodes:
            lines.wait_for("ready", 60)
        assert all(f"MAVLink {B_ADDR}:" in line for _, lines in nodes for line in lines.seen[:2])

        run = _start(hosts.on_a(*_swarmctl(
            "run", str(DEMO), "--connect", ROUTER, "--nodes", "--mavlink-host", A_ADDR,
            *SPEEDUP, "--policy", "best-single", "--out", str(tmp_path / "out"))),
            tmp_path / "run.log")
        procs.append(run)
        flight = Lines(run)
        flight.wait_for("started 4 vehicles", 60)
        # Every socket of either host is on its own address or its loopback: nothing is
        # bound to a wildcard or a multicast group (zenoh's scouting would be, on 7446).
        for ns, addr in ((hosts.a, A_ADDR), (hosts.b, B_ADDR)):
            local = _sockets(ns)
            assert local and all(s.rsplit(":", 1)[0] in (addr, "127.0.0.1") for s in local), local
        # The first target's tasks are in flight now, on vehicle 2 or 3: best-single gives
        # each to the best follower, which at that spot is one of them.
        flight.wait_for("leader reached", 30)
        killed, _ = nodes[1]  # vehicles 2 and 3; the leader (0) and 1 fly on
        killed_at = time.time()
        killed.kill()
        killed.wait(10)
        assert run.wait(60) == 1, (tmp_path / "run.log").read_text()[-3000:]  # two lost
        flight.wait_for("left the bus; re-planning", 5)  # said on the terminal too
        # The stages' tensors crossed the link (with B on A's /dev/shm, 0.4 MB did, not 24).
        assert _received_bytes(hosts.a) > 5_000_000
        report = json.loads((tmp_path / "out" / "report.json").read_text())
        assert {s: v["status"] for s, v in report["vehicles"].items()} == {
            "1": "completed", "2": "completed", "3": "lost", "4": "lost"}
        assert all(t["reached_s"] is not None for t in report["targets"])
        dnn = report["dnn"]
        assert dnn["tasks"] == dnn["completed"] == 12 and dnn["lost"] == 0, dnn["lost_tasks"]
        left = [e for e in dnn["vehicle_events"] if e["event"] == "left"]
        assert sorted(e["vehicle"] for e in left) == [2, 3]
        assert max(e["at"] for e in left) - killed_at < 2.0  # the router saw the link close
        rerun = [r for r in dnn["per_task"] if r["reassigned"]]
        assert rerun and all({2, 3}.isdisjoint(r["ran"]["uavs"]) for r in rerun)
        nodes[0][0].send_signal(signal.SIGTERM)
        assert nodes[0][0].wait(20) == 0
    finally:
        for proc in reversed(procs):
            if proc.poll() is None:
                proc.kill()
                proc.wait(10)
