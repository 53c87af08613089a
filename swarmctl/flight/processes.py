"""`swarmctl run --processes`: one OS process per vehicle on localhost, cleaned up on exit.

One fork server (`python -m vehicles_sim.fork_server`) imports torch and builds the model
once, then forks every vehicle process from itself (its MAVLink endpoint plus its compute
node, policy agent and liveliness token), so they share that memory. The server starts in
its own session, so a Ctrl-C at the terminal reaches only `swarmctl run`, which sends the
vehicles home first and then stops them (SIGTERM, then SIGKILL after a grace period).

Every vehicle binds ports the OS picks and reports its MAVLink address when ready; only then
does this side pick the controller's MAVLink ports (unless the layout pins them) and tell
each vehicle where to send, so no vehicle can take them first. `kill` and `restart` are
what the failover tests and a rejoining vehicle use.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from swarmctl.errors import UserError
from vehicles_sim.bus.nodes import format_address

GRACE_S = 5.0
READY_BASE_S = 60.0
READY_PER_VEHICLE_S = 1.0
"""The default ready timeout: the fork server's start (torch and the model, once) plus the
vehicles' own starts, which take turns on the cores (docs/deploy.md has the measurements)."""


def ready_timeout(vehicles: int) -> float:
    """Seconds `swarmctl run --processes` waits for all `vehicles` to be ready by default."""
    return READY_BASE_S + READY_PER_VEHICLE_S * vehicles


@dataclass(frozen=True)
class FleetLayout:
    """What every vehicle process of a run shares, and where the controller listens."""

    run: str
    vehicles: int
    home: tuple[float, float, float]
    spacing_m: float
    speedup: float
    hub: str
    """The leader's zenoh endpoint (peer mode) or the router's (`router=True`)."""
    offboard_base_port: int | None = None
    """Vehicle i sends to this + i; None: free ports, picked once every vehicle is up."""
    gcs_port: int | None = None
    """The ground port every vehicle sends to; None: the port after the offboard block."""
    controller_host: str = "127.0.0.1"
    """Where the controller's MAVLink ports listen (`run --mavlink-host`): the vehicles send
    there, as the embedded vehicles do."""
    router: bool = False
    model: str = "yolov5s"
    input_size: int = 320
    policy_key: Path | None = None
    params: tuple[str, ...] = ()
    credentials: Path | None = None
    """The run's bus credentials file (`vehicles_sim.bus.auth`)."""
    signing_key: Path | None = None
    """The MAVLink 2 signing key file (`vehicles_sim.signing`)."""

    def argv(self) -> list[str]:
        """The fork server's command line (`vehicles_sim.node.fleet_parser`)."""
        lat, lon, alt = self.home
        argv = [sys.executable, "-m", "vehicles_sim.fork_server",
                "--vehicles", str(self.vehicles), "--run", self.run,
                "--speedup", f"{self.speedup:g}", "--home", f"{lat!r},{lon!r},{alt!r}",
                "--spacing", f"{self.spacing_m:g}", "--connect", self.hub,
                "--model", self.model, "--input-size", str(self.input_size)]
        if self.router:
            argv.append("--router")
        if self.policy_key is not None:
            argv += ["--policy-key", str(self.policy_key)]
        if self.credentials is not None:
            argv += ["--bus-credentials", str(self.credentials)]
        if self.signing_key is not None:
            argv += ["--signing-key", str(self.signing_key)]
        for param in self.params:
            argv += ["--param", param]
        return argv


@dataclass
class _Events:
    """What the fork server has said, by vehicle index (guarded by `VehicleProcesses.cond`)."""

    up: bool = False
    ended: bool = False
    """The server's stdout closed: it is gone, and so is every vehicle."""
    pids: dict[int, int] = field(default_factory=dict)
    ready: dict[int, str] = field(default_factory=dict)
    """Index -> the MAVLink address (HOST:PORT) that vehicle listens on."""
    exited: dict[int, int] = field(default_factory=dict)
    failed: dict[int, str] = field(default_factory=dict)

    def take(self, line: str) -> None:
        verb, _, rest = line.strip().partition(" ")
        index_text, _, arg = rest.partition(" ")
        if verb == "up":
            self.up = True
        elif verb == "spawned":
            self.pids[int(index_text)] = int(arg)
        elif verb == "ready":
            self.ready[int(index_text)] = arg
        elif verb == "exited":
            self.exited[int(index_text)] = int(arg)
        elif verb == "failed":
            self.failed[int(index_text)] = arg

    def forget(self, index: int) -> None:
        for table in (self.pids, self.ready, self.exited, self.failed):
            table.pop(index, None)


class VehicleProcesses:
    """The vehicle processes of one run; a context manager that always reaps them."""

    def __init__(self, layout: FleetLayout, ready_timeout_s: float | None = None):
        self.layout = layout
        self.ready_timeout_s = ready_timeout_s or ready_timeout(layout.vehicles)
        self.base_port = layout.offboard_base_port
        self.gcs_port = layout.gcs_port
        self.startup_s: float | None = None
        """Seconds from starting the fork server to every vehicle ready."""
        self.cond = threading.Condition()
        self.events = _Events()
        self._server: subprocess.Popen[bytes] | None = None
        self._reader: threading.Thread | None = None

    @property
    def pids(self) -> dict[int, int]:
        """Index -> pid of every vehicle process started (including ones that exited)."""
        with self.cond:
            return dict(self.events.pids)

    @property
    def addresses(self) -> dict[int, str]:
        """Index -> HOST:PORT each ready vehicle's MAVLink endpoint listens on."""
        with self.cond:
            return dict(self.events.ready)

    @property
    def server_pid(self) -> int | None:
        return self._server.pid if self._server is not None else None

    def __enter__(self) -> VehicleProcesses:
        t0 = time.monotonic()
        deadline = t0 + self.ready_timeout_s
        try:
            self._start_server()
            self._wait(lambda e: e.up, deadline, lambda: "the vehicle fork server")
            everyone = range(self.layout.vehicles)
            for i in everyone:
                self._command(f"spawn {i}")
            self._wait_ready(everyone, deadline)
            self._pick_ports()
            for i in everyone:
                self._send_destinations(i)
        except BaseException:
            self.close()
            raise
        self.startup_s = time.monotonic() - t0
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _start_server(self) -> None:
        self._server = subprocess.Popen(
            self.layout.argv(), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            start_new_session=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
        self._reader = threading.Thread(target=self._read, name="fork-server", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self._server is not None and self._server.stdout is not None
        for line in self._server.stdout:
            with self.cond:
                self.events.take(line.decode())
                self.cond.notify_all()
        with self.cond:
            self.events.ended = True
            self.cond.notify_all()

    def _command(self, line: str) -> None:
        assert self._server is not None and self._server.stdin is not None
        try:
            self._server.stdin.write((line + "\n").encode())
            self._server.stdin.flush()
        except BrokenPipeError:
            raise UserError(f"the vehicle fork server exited ({self._server.poll()})") from None

    def _wait(self, done: Callable[[_Events], bool], deadline: float,
              late: Callable[[], str]) -> None:
        """Wait until `done(events)`; a UserError when the server ends, or `late()` when
        time runs out."""
        with self.cond:
            while not done(self.events):
                left = deadline - time.monotonic()
                if self.events.ended:
                    code = self._server.wait() if self._server is not None else None
                    raise UserError(f"the vehicle fork server exited with {code}")
                if left <= 0:
                    raise UserError(f"{late()} not ready after {self.ready_timeout_s:g} s "
                                    "(--ready-timeout)")
                self.cond.wait(left)

    def _wait_ready(self, indices: Iterable[int], deadline: float) -> None:
        """Block until every vehicle of `indices` is ready; a UserError names the first that
        exited or could not start, or those still missing at the deadline."""
        wanted = list(indices)

        def done(e: _Events) -> bool:
            for i in wanted:
                if i in e.failed:
                    raise UserError(f"vehicle process {i} could not start: {e.failed[i]}")
                if i in e.exited and i not in e.ready:
                    raise UserError(f"vehicle process {i} exited with {e.exited[i]}")
            return all(i in e.ready for i in wanted)

        def late() -> str:
            missing = [i for i in wanted if i not in self.events.ready]
            more = " ..." if len(missing) > 8 else ""
            return (f"{len(wanted) - len(missing)} of {len(wanted)} vehicle processes ready; "
                    f"{', '.join(map(str, missing[:8]))}{more}")

        self._wait(done, deadline, late)

    def _pick_ports(self) -> None:
        """The controller's MAVLink ports, chosen now that every vehicle has bound its own."""
        from swarmctl.flight.run import free_udp_port_block

        n = self.layout.vehicles
        if self.base_port is None:
            self.base_port = free_udp_port_block(n + (self.gcs_port is None),
                                                 self.layout.controller_host)
        if self.gcs_port is None:
            self.gcs_port = self.base_port + n

    def _send_destinations(self, index: int) -> None:
        assert self.base_port is not None and self.gcs_port is not None
        host = format_address(self.layout.controller_host, self.base_port + index)
        self._command(f"send {index} {host} "
                      f"{format_address(self.layout.controller_host, self.gcs_port)}")

    def _signal(self, indices: Iterable[int], signum: int) -> None:
        for i in indices:
            self._command(f"signal {i} {signum}")

    def _wait_exited(self, indices: Sequence[int], timeout_s: float) -> list[int]:
        """Wait for `indices` to exit; those still running after `timeout_s`."""
        deadline = time.monotonic() + timeout_s
        with self.cond:
            while True:
                left = [i for i in indices if i not in self.events.exited]
                if not left or self.events.ended or time.monotonic() >= deadline:
                    return [] if self.events.ended else left
                self.cond.wait(deadline - time.monotonic())

    def kill(self, index: int) -> None:
        """SIGKILL one vehicle (a crash: no goodbye on any socket)."""
        self._signal([index], signal.SIGKILL)
        self._wait_exited([index], GRACE_S)

    def restart(self, index: int) -> None:
        """Start vehicle `index` again; it rejoins the bus and waits for its next mission."""
        with self.cond:
            self.events.forget(index)
        self._command(f"spawn {index}")
        self._wait_ready([index], time.monotonic() + self.ready_timeout_s)
        self._send_destinations(index)

    def close(self, indices: Sequence[int] | None = None) -> None:
        """SIGTERM the vehicles, SIGKILL what is still up after the grace period; with no
        `indices`, every vehicle and then the fork server."""
        server = self._server
        if server is None:
            return
        with self.cond:
            live = [i for i in (indices if indices is not None else self.events.pids)
                    if i in self.events.pids and i not in self.events.exited]
        if server.poll() is None:
            try:
                self._signal(live, signal.SIGTERM)
                self._signal(self._wait_exited(live, GRACE_S), signal.SIGKILL)
                self._wait_exited(live, GRACE_S)
            except UserError:  # the server is gone, and its vehicles with it
                pass
        if indices is not None:
            return
        self._server = None
        assert server.stdin is not None
        with contextlib.suppress(BrokenPipeError):
            server.stdin.close()  # the server stops whatever is left and exits
        with self.cond:
            if not self.events.up:  # still loading torch, it reads no stdin: nothing forked
                server.terminate()
        try:
            server.wait(2 * GRACE_S + 1)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
        if self._reader is not None:
            self._reader.join(GRACE_S)
        if server.stdout is not None:
            server.stdout.close()
