"""`swarmctl run --processes`: one OS process per vehicle on localhost, cleaned up on exit.

Each runs `python -m vehicles_sim.node` (its MAVLink endpoint plus its compute node, policy
agent and liveliness token). They start in their own session, so a Ctrl-C at the terminal
reaches only `swarmctl run`, which sends the vehicles home first and then stops them
(SIGTERM, then SIGKILL after a grace period). `kill` and `restart` are what the failover
tests and a rejoining vehicle use.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from swarmctl.errors import UserError

READY = "ready"
GRACE_S = 5.0


@dataclass(frozen=True)
class FleetLayout:
    """Where every vehicle process listens and sends (MAVLink and zenoh)."""

    run: str
    vehicles: int
    home: tuple[float, float, float]
    spacing_m: float
    speedup: float
    offboard_base_port: int
    gcs_port: int
    hub: str
    """The leader's zenoh endpoint (peer mode) or the router's (`router=True`)."""
    router: bool = False
    model: str = "yolov5s"
    input_size: int = 320
    policy_key: Path | None = None
    params: tuple[str, ...] = ()
    credentials: Path | None = None
    """The run's bus credentials file (`vehicles_sim.bus.auth`)."""
    signing_key: Path | None = None
    """The MAVLink 2 signing key file (`vehicles_sim.signing`)."""

    def argv(self, index: int) -> list[str]:
        from vehicles_sim.bus.config import free_tcp_endpoint

        lat, lon, alt = self.home
        argv = [sys.executable, "-m", "vehicles_sim.node", "--index", str(index),
                "--vehicles", str(self.vehicles), "--run", self.run,
                "--speedup", f"{self.speedup:g}", "--home", f"{lat!r},{lon!r},{alt!r}",
                "--spacing", f"{self.spacing_m:g}",
                "--offboard-port", str(self.offboard_base_port),
                "--gcs-port", str(self.gcs_port), "--connect", self.hub,
                "--model", self.model, "--input-size", str(self.input_size)]
        argv += ["--router"] if self.router else ["--listen", free_tcp_endpoint()]
        if self.policy_key is not None:
            argv += ["--policy-key", str(self.policy_key)]
        if self.credentials is not None:
            argv += ["--bus-credentials", str(self.credentials)]
        if self.signing_key is not None:
            argv += ["--signing-key", str(self.signing_key)]
        if index == 0:
            argv.append("--no-policy-agent")
        for param in self.params:
            argv += ["--param", param]
        return argv


class VehicleProcesses:
    """The vehicle processes of one run; a context manager that always reaps them."""

    def __init__(self, layout: FleetLayout, ready_timeout_s: float = 60.0):
        self.layout = layout
        self.ready_timeout_s = ready_timeout_s
        self.procs: dict[int, subprocess.Popen[str]] = {}

    def __enter__(self) -> VehicleProcesses:
        try:
            for i in range(self.layout.vehicles):
                self._spawn(i)
            for i in range(self.layout.vehicles):
                self._wait_ready(i)
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _spawn(self, index: int) -> None:
        self.procs[index] = subprocess.Popen(
            self.layout.argv(index), stdout=subprocess.PIPE, text=True,
            start_new_session=True, env={**os.environ, "OMP_NUM_THREADS": "1"})

    def _wait_ready(self, index: int) -> None:
        """Block until vehicle `index` prints `ready` (model built, bus and MAVLink up)."""
        proc = self.procs[index]
        assert proc.stdout is not None
        line: list[str] = []
        reader = threading.Thread(target=lambda: line.append(proc.stdout.readline()),
                                  daemon=True)
        reader.start()
        reader.join(self.ready_timeout_s)
        if not line or line[0].strip() != READY:
            code = proc.poll()
            why = f"exited with {code}" if code is not None else (
                f"not ready after {self.ready_timeout_s:g} s")
            raise UserError(f"vehicle process {index} {why}")

    def kill(self, index: int) -> None:
        """SIGKILL one vehicle (a crash: no goodbye on any socket)."""
        proc = self.procs[index]
        proc.kill()
        proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()

    def restart(self, index: int) -> None:
        """Start vehicle `index` again; it rejoins the bus and waits for its next mission."""
        self._spawn(index)
        self._wait_ready(index)

    def close(self, indices: Sequence[int] | None = None) -> None:
        """SIGTERM every process, SIGKILL what is still up after the grace period."""
        procs = [self.procs[i] for i in (indices if indices is not None else self.procs)]
        for proc in procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + GRACE_S
        for proc in procs:
            try:
                proc.wait(max(deadline - time.monotonic(), 0.01))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            if proc.stdout is not None:
                proc.stdout.close()
