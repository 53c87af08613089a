"""`swarmctl bench processes`: `swarmctl run --processes` at several swarm sizes, measured
from outside, as a user runs it.

Each row flies one small mission (four targets, two DNN tasks each) with N vehicle
processes and samples the PSS of every process the run started (/proc/PID/smaps_rollup).
PSS charges each shared page to the processes that map it in equal parts, so the fleet's
PSS adds up to the memory it really takes, which RSS (every shared page counted in full in
every process) does not.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from vehicles_sim.fork_server import SERVER_NAME

SAMPLE_S = 1.0
VEHICLE_PREFIX = "vehicle "
"""/proc/PID/comm of a vehicle process (`vehicles_sim.fork_server`)."""
READY_LINE = "vehicle processes ready in "

MISSION = """\
name: procs{n}
origin: {{lat: 47.397742, lon: 8.545594, alt_m: 488}}
altitude_m: 60
speed_mps: 20
swarm: {{vehicles: {n}, formation: v, spacing_m: 25}}
bus: {{tasks_per_target: 2}}
targets:
  - {{id: T1, east_m: 420.0, north_m: 310.0, task_gb: 12.0}}
  - {{id: T2, east_m: 950.0, north_m: -180.0, task_gb: 30.0}}
  - {{id: T3, east_m: 1400.0, north_m: 620.0, task_gb: 8.0}}
  - {{id: T4, east_m: 600.0, north_m: 1250.0, task_gb: 22.0}}
"""


@dataclass
class Row:
    vehicles: int
    exit_code: int | None
    completed: int
    """Vehicles that completed the mission."""
    tasks: int
    tasks_completed: int
    lost: int
    startup_s: float | None
    """From starting the fork server to every vehicle ready (the run's own line)."""
    wall_s: float
    vehicle_pss_ready_mb: float | None
    """Mean PSS of a vehicle process at the first sample after all were ready."""
    vehicle_pss_peak_mb: float | None
    """Mean over the vehicle processes of each one's highest sample."""
    vehicle_pss_max_mb: float | None
    server_pss_mb: float | None
    """The fork server's PSS at the same sample as `vehicle_pss_ready_mb`."""
    total_pss_peak_mb: float | None
    """The highest sum over the fork server and every vehicle process."""


def children(pid: int) -> set[int]:
    kids: set[int] = set()
    try:
        for task in Path(f"/proc/{pid}/task").iterdir():
            kids |= {int(c) for c in (task / "children").read_text().split()}
    except OSError:
        pass
    return kids


def descendants(pid: int) -> set[int]:
    found: set[int] = set()
    todo = [pid]
    while todo:
        for kid in children(todo.pop()) - found:
            found.add(kid)
            todo.append(kid)
    return found


def pss_kb(pid: int) -> int | None:
    """The process's PSS in KiB; None once it is gone."""
    try:
        for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
            if line.startswith("Pss:"):
                return int(line.split()[1])
    except OSError:
        pass
    return None


def comm(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/comm").read_text().strip()
    except OSError:
        return ""


class Sampler:
    """PSS of the fork server and of every vehicle process below one run, once all are
    ready and at their peaks."""

    def __init__(self, root: int):
        self.root = root
        self.vehicle_peak: dict[int, int] = {}
        self.vehicle_ready: dict[int, int] = {}
        """PSS at the first sample taken once the run said every vehicle was ready."""
        self.server_ready = 0
        self.total_peak = 0
        self._ready_taken = False

    def sample(self, ready: bool) -> None:
        total = 0
        for pid in descendants(self.root):
            name = comm(pid)
            if name != SERVER_NAME and not name.startswith(VEHICLE_PREFIX):
                continue
            kb = pss_kb(pid)
            if kb is None:
                continue
            total += kb
            if name == SERVER_NAME:
                if ready and not self._ready_taken:
                    self.server_ready = kb
                continue
            self.vehicle_peak[pid] = max(self.vehicle_peak.get(pid, 0), kb)
            if ready and not self._ready_taken:
                self.vehicle_ready[pid] = kb
        self._ready_taken |= ready
        self.total_peak = max(self.total_peak, total)


def _mb(kbs: list[int]) -> float | None:
    return round(sum(kbs) / len(kbs) / 1024, 1) if kbs else None


def run_one(vehicles: int, speedup: float, work: Path, timeout_s: float) -> Row:
    """Fly the bench mission with `vehicles` vehicle processes; its row."""
    work.mkdir(parents=True, exist_ok=True)
    mission, out = work / f"procs{vehicles}.yaml", work / f"out{vehicles}"
    mission.write_text(MISSION.format(n=vehicles))
    t0 = time.perf_counter()
    with (work / f"stdout{vehicles}.log").open("w") as stdout:
        proc = subprocess.Popen(
            [sys.executable, "-m", "swarmctl", "run", str(mission), "--processes",
             "--speedup", f"{speedup:g}", "--out", str(out)],
            stdout=stdout, stderr=subprocess.PIPE, text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"})  # its lines as they are printed
        startup: list[float] = []
        reader = threading.Thread(target=_read_startup, daemon=True,
                                  args=(proc, startup, work / f"stderr{vehicles}.log"))
        reader.start()
        sampler = Sampler(proc.pid)
        deadline = time.monotonic() + timeout_s
        while proc.poll() is None:
            if time.monotonic() > deadline:
                proc.terminate()
                proc.wait(60)
                break
            sampler.sample(ready=bool(startup))
            time.sleep(SAMPLE_S)
        reader.join(5)
    wall_s = time.perf_counter() - t0
    report = _report(out / "report.json")
    dnn = report.get("dnn", {})
    peaks = list(sampler.vehicle_peak.values())
    return Row(
        vehicles=vehicles, exit_code=proc.returncode,
        completed=sum(v["status"] == "completed" for v in report.get("vehicles", {}).values()),
        tasks=dnn.get("tasks", 0), tasks_completed=dnn.get("completed", 0),
        lost=dnn.get("lost", 0), startup_s=startup[0] if startup else None,
        wall_s=round(wall_s, 1), vehicle_pss_ready_mb=_mb(list(sampler.vehicle_ready.values())),
        vehicle_pss_peak_mb=_mb(peaks),
        vehicle_pss_max_mb=round(max(peaks) / 1024, 1) if peaks else None,
        server_pss_mb=round(sampler.server_ready / 1024, 1) if sampler.server_ready else None,
        total_pss_peak_mb=round(sampler.total_peak / 1024, 1) if sampler.total_peak else None)


def _read_startup(proc: subprocess.Popen[str], startup: list[float], log: Path) -> None:
    """Take the run's 'N vehicle processes ready in X s' line (on its stderr, which keeps
    stdout for `--json`); copy every line to `log`."""
    assert proc.stderr is not None
    with log.open("w") as copy:
        for line in proc.stderr:
            copy.write(line)
            if READY_LINE in line and not startup:
                startup.append(float(line.split(READY_LINE)[1].split()[0]))


def _report(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def rows_as_json(rows: list[Row]) -> str:
    return json.dumps([asdict(r) for r in rows], indent=2)
