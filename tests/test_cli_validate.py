"""`swarmctl validate` through the real entry point: exit codes and one-line messages."""

from __future__ import annotations

import json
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


def test_json_is_one_object_for_a_good_and_a_bad_file(tmp_path: Path) -> None:
    res = run_cli("validate", "missions/demo.yaml", "--json")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout) == {
        "file": "missions/demo.yaml", "valid": True, "mission": "demo", "targets": 6,
        "task_gb": 92.0, "vehicles": 4, "planner": "randomized-greedy"}
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\norigin: {lat: 47, lon: 8}\naltitude_m: -5\n")
    res = run_cli("validate", str(bad), "--json")
    assert res.returncode == 2 and res.stderr == ""
    doc = json.loads(res.stdout)
    assert (doc["valid"], doc["field"], doc["line"]) == (False, "altitude_m", 3)
    assert doc["error"].startswith(f"{bad}:3:")


def test_piped_output_is_not_wrapped(tmp_path: Path) -> None:
    deep = tmp_path / ("a-directory-with-a-long-name-" * 4) / "mission file.yaml"
    deep.parent.mkdir()
    deep.write_text((ROOT / "missions" / "demo.yaml").read_text())
    res = run_cli("validate", str(deep))
    assert res.returncode == 0, res.stderr
    assert res.stdout.splitlines() == [
        f"ok {deep}: 'demo', 6 targets (92.0 GB), 4 vehicles, planner randomized-greedy"]
