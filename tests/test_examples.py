"""Every script in examples/ runs as a user would run it, from the repository root."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT_S = 120


def run_example(name: str, *args: str) -> str:
    done = subprocess.run([sys.executable, f"examples/{name}", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=TIMEOUT_S)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_every_example_has_a_test() -> None:
    tested = {"plan_mission.py", "fly_demo.py", "sim_telemetry.py"}
    assert {p.name for p in (ROOT / "examples").glob("*.py")} == tested


def test_plan_mission_prints_the_order() -> None:
    out = run_example("plan_mission.py", "missions/demo.yaml").splitlines()
    order = next(line for line in out if line.startswith("order: ")).removeprefix("order: ")
    stops = order.split(" -> ")
    assert stops[0] == stops[-1] == "origin"
    assert sorted(stops[1:-1]) == [f"T{i}" for i in range(1, 7)]
    assert [line.split()[1] for line in out if line.strip()[:1].isdigit()] == stops[1:-1]


def test_fly_demo_flies_and_reads_its_report(tmp_path: Path) -> None:
    out = run_example("fly_demo.py", str(tmp_path))
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["outcome"]["result"] == "success"
    assert (tmp_path / "flight.png").is_file()
    assert f"targets reached: {' '.join(report['route'])}; result success" in out
    assert out.count(": completed,") == len(report["vehicles"]) == 4


def test_sim_telemetry_reads_a_vehicle_over_pymavlink() -> None:
    out = run_example("sim_telemetry.py")
    assert "vehicle 1: mode STABILIZE" in out
    assert "position 47.397742, 8.545594, 0.0 m above home" in out
    assert "battery 100 %" in out
