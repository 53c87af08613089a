"""`swarmctl view REPORT_DIR`: a finished run replayed from its files agrees with its report."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from swarmctl.view.replay import Replay, read_run
from tests.conftest import free_tcp_port
from tests.mission_texts import two_vehicles

pytestmark = pytest.mark.slow

MISSION = two_vehicles("replayed")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One short flight without the DNN stage, as `swarmctl run` writes it."""
    tmp = tmp_path_factory.mktemp("replay")
    (tmp / "m.yaml").write_text(MISSION)
    done = subprocess.run([sys.executable, "-m", "swarmctl", "run", str(tmp / "m.yaml"),
                           "--speedup", "200", "--no-dnn", "--out", str(tmp / "out")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    return tmp / "out"


def test_replay_rebuilds_what_the_ground_saw(run_dir: Path) -> None:
    report = json.loads((run_dir / "report.json").read_text())
    files = read_run(run_dir)
    wall = files.packets[-1][0] - files.packets[0][0]
    now = [0.0]
    replay = Replay(files, rate=1.0, clock=lambda: now[0])
    first = replay()
    assert first is not None and first["state"] == "flying"
    assert first["progress"]["targets_reached"] == 0
    assert all(v["status"] == "flying" for v in first["vehicles"])
    steps = []
    for i in range(1, 41):
        now[0] = wall * i / 40
        doc = replay()
        assert doc is not None
        steps.append((doc["t_s"] or 0.0, doc["progress"]["targets_reached"]))
    assert steps == sorted(steps)  # time and progress only go forward
    assert 1 in [reached for _, reached in steps]  # and are seen half-way
    now[0] = wall + 1.0
    last = replay()
    assert last is not None and last["state"] == "ended"
    # The view rounds times to 0.1 s; the tlog's and the report's clocks differ by a tick.
    assert [s["reached_s"] for s in last["route"]["stops"]] == [
        pytest.approx(t["reached_s"], abs=0.1) for t in report["targets"]]
    assert {str(v["sysid"]): (v["status"], v["items_reached"]) for v in last["vehicles"]} == {
        s: (row["status"], row["items_reached"]) for s, row in report["vehicles"].items()}
    lead = last["vehicles"][0]
    assert abs(lead["east_m"]) < 1.0 and abs(lead["north_m"]) < 1.0  # home again
    assert last["dnn"] is None


def test_swarmctl_view_serves_the_replay_until_ctrl_c(run_dir: Path) -> None:
    port = free_tcp_port()
    # Started with SIGINT ignored, as a non-interactive shell starts a background job.
    proc = subprocess.Popen([sys.executable, "-m", "swarmctl", "view", str(run_dir),
                             "--listen", str(port), "--rate", "100"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().startswith(f"view: http://127.0.0.1:{port}/")
        deadline = time.monotonic() + 20
        while True:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/snapshot.json") as r:
                doc = json.load(r)
            if doc["state"] == "ended" or time.monotonic() > deadline:
                break
            time.sleep(0.2)
        assert doc["mission"] == "replayed" and doc["state"] == "ended"
        assert doc["progress"]["targets_reached"] == 2
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
