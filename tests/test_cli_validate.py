"""`swarmctl validate` through the real entry point: exit codes and one-line messages."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "swarmctl", *args], capture_output=True, text=True, cwd=ROOT
    )


def test_demo_validates() -> None:
    res = run_cli("validate", "missions/demo.yaml")
    assert res.returncode == 0, res.stderr
    assert "6 targets" in res.stdout


def test_bad_field_names_file_field_and_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "name: x\norigin: {lat: 47, lon: 8}\naltitude_m: 50\nspeed_mps: 10\n"
        "swarm: {vehicles: 3}\ntargets:\n  - {id: a, east_m: 1, north_m: 2, task_gb: -4}\n"
    )
    res = run_cli("validate", str(bad))
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert f"{bad}:7:" in res.stderr
    assert "targets[0].task_gb" in res.stderr
