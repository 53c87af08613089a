"""Ctrl-C under `swarmctl run --processes`: vehicles home and landed, report written, no
vehicle process left behind."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from swarmctl.bench.processes_pss import VEHICLE_PREFIX, comm, descendants
from vehicles_sim.fork_server import SERVER_NAME

pytestmark = pytest.mark.slow

MISSION = """\
name: interrupt
origin: {lat: 47.397742, lon: 8.545594}
altitude_m: 20
speed_mps: 20
swarm: {vehicles: 3, formation: line, spacing_m: 10}
bus: {tasks_per_target: 2}
targets:
  - {id: A, east_m: 150.0, north_m: 0.0, task_gb: 2.0}
  - {id: B, east_m: 600.0, north_m: 400.0, task_gb: 1.0}
"""


def _fleet(pid: int) -> set[int]:
    """The fork server and the vehicle processes below `pid`, from /proc."""
    return {p for p in descendants(pid) if comm(p) == SERVER_NAME
            or comm(p).startswith(VEHICLE_PREFIX)}


def _running(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _start(mission: Path, out: Path) -> tuple[subprocess.Popen[str], set[int]]:
    """A `swarmctl run --processes` flying, once its leader has reached target A, and every
    process it started (fork server, vehicles). Its own process group, as a shell gives a
    foreground job."""
    proc = subprocess.Popen([sys.executable, "-m", "swarmctl", "run", str(mission),
                             "--processes", "--speedup", "5", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "COLUMNS": "200"}, start_new_session=True)
    assert proc.stdout is not None
    for line in proc.stdout:
        if "leader reached A" in line:
            break
    started = _fleet(proc.pid)
    assert len(started) == 4 and all(_running(p) for p in started)
    time.sleep(0.3)  # the target's DNN tasks are in flight on the vehicle processes
    return proc, started


@pytest.mark.parametrize("stop", ["ctrl-c", "sigterm"])
def test_ctrl_c_or_sigterm_lands_everyone_writes_the_report_and_reaps_every_vehicle(
        tmp_path: Path, stop: str) -> None:
    """Ctrl-C is SIGINT to the process group; SIGTERM (issue 17, case 7: it exited 143 at
    once, wrote no report and left 4 vehicle processes running) goes to the run alone."""
    mission, out = tmp_path / "m.yaml", tmp_path / "out"
    mission.write_text(MISSION)
    proc, vehicles = _start(mission, out)
    try:
        if stop == "ctrl-c":
            os.killpg(proc.pid, signal.SIGINT)
        else:
            proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, stderr[-2000:]
    assert "interrupted: returning 3 vehicles to launch" in stdout
    report = json.loads((out / "report.json").read_text())
    assert report["interrupted"] is True
    assert set(report["vehicles"]) == {"1", "2", "3"}
    for row in report["vehicles"].values():
        assert row["status"] == "interrupted"
        assert row["reason"].endswith("landed")
    assert report["dnn"]["tasks"] >= 2
    assert report["dnn"]["completed"] + report["dnn"]["lost"] == report["dnn"]["tasks"]
    assert not [p for p in vehicles if _running(p)]


def test_vehicle_processes_die_with_a_run_killed_outright(tmp_path: Path) -> None:
    """SIGKILL gives the run no chance to stop its vehicles: they die with it (the kernel's
    parent-death signal), instead of flying on with PPID 1."""
    mission, out = tmp_path / "m.yaml", tmp_path / "out"
    mission.write_text(MISSION)
    proc, vehicles = _start(mission, out)
    try:
        proc.kill()
        proc.wait(10)
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and any(_running(p) for p in vehicles):
            time.sleep(0.2)
        assert not [p for p in vehicles if _running(p)]
    finally:
        for p in vehicles:
            if _running(p):
                os.kill(p, signal.SIGKILL)
