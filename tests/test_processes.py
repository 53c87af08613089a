"""`swarmctl run missions/demo.yaml --processes`: every vehicle its own OS process."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.dnn_helpers import DEMO

pytestmark = pytest.mark.slow


def test_demo_flies_and_runs_every_dnn_task_across_vehicle_processes(tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "swarmctl", "run", str(DEMO), "--processes",
                           "--out", str(tmp_path)], capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr[-2000:]
    report = json.loads((tmp_path / "report.json").read_text())
    assert {v["status"] for v in report["vehicles"].values()} == {"completed"}
    dnn = report["dnn"]
    assert dnn["tasks"] == 12 and dnn["completed"] == 12 and dnn["lost"] == 0
    assert dnn["policy_versions"] == {"0": 12}
    rows = dnn["per_task"]
    assert [r["target"] for r in rows] == [t for t in report["route"] for _ in range(2)]
    assert all(r["status"] == "completed" and r["latency_wall_s"] > 0 for r in rows)
    assert any(u != 0 for r in rows for u in r["ran"]["uavs"])  # followers computed
    assert dnn["latency_wall_mean_s"] == pytest.approx(
        sum(r["latency_wall_s"] for r in rows) / 12, abs=1e-5)
    bus_run = json.loads((tmp_path / "bus.json").read_text())["run"]
    assert re.fullmatch(r"demo-[0-9a-f]{8}", bus_run) and dnn["run"] == bus_run
