"""`swarmctl plan`, `missions generate` and `bench planner` through the real entry point."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from swarmctl.cli import main

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted(p.name for p in (ROOT / "missions").glob("*.yaml"))


def test_shipped_missions_include_the_paper_set() -> None:
    assert {"demo.yaml", *(f"paper-w{w}.yaml" for w in (10, 20, 30, 40, 50))} <= set(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_plan_writes_the_four_files(tmp_path: Path, name: str) -> None:
    assert main(["plan", str(ROOT / "missions" / name), "--out", str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["plan.json", "route.png", "mission.plan", "mission.waypoints"])
    doc = json.loads((tmp_path / "plan.json").read_text())
    assert {"mission", "method", "seed", "sequence", "cost", "distance_m", "legs"} <= set(doc)
    n = len(doc["sequence"])
    assert len(doc["legs"]) == n + 1
    assert doc["legs"][0]["from"] == doc["legs"][-1]["to"] == "origin"
    assert {"from", "to", "distance_m", "t_next_s", "t_q_s"} == set(doc["legs"][0])
    assert sum(leg["distance_m"] for leg in doc["legs"]) == pytest.approx(doc["distance_m"])
    greedy = doc["baseline"]["greedy"]
    assert sorted(greedy["sequence"]) == sorted(doc["sequence"])
    assert doc["cost"] <= greedy["cost"] + 1e-6
    assert (tmp_path / "route.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len((tmp_path / "mission.waypoints").read_text().splitlines()) == n + 4


def test_plan_subprocess_and_bad_file(tmp_path: Path) -> None:
    res = subprocess.run([sys.executable, "-m", "swarmctl", "plan", "missions/demo.yaml",
                          "--out", str(tmp_path)], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert "gain over greedy" in res.stdout
    res = subprocess.run([sys.executable, "-m", "swarmctl", "plan", str(tmp_path / "none.yaml")],
                         capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "cannot read file" in res.stderr


@pytest.mark.parametrize("w", [10, 50])
def test_generate_reproduces_the_shipped_paper_missions(tmp_path: Path, w: int) -> None:
    out = tmp_path / f"paper-w{w}.yaml"
    assert main(["missions", "generate", "--targets", str(w), "--seed", "1", "--out",
                 str(out)]) == 0
    shipped = (ROOT / "missions" / f"paper-w{w}.yaml").read_text().splitlines()
    assert out.read_text().splitlines()[3:] == shipped[3:]


def test_bench_planner_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "planner", "--sizes", "8", "--instances", "2", "--reference-s",
                 "0.05", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["targets"] for r in rows] == [8]
    row = rows[0]
    assert set(row["cost"]) == {"greedy", "alg1", "alg1+2opt", "reference"}
    assert row["reduction_pct"]["greedy"] == 0.0
    assert row["cost"]["alg1+2opt"] <= row["cost"]["alg1"]


def test_bench_planner_bad_sizes() -> None:
    assert main(["bench", "planner", "--sizes", "ten"]) == 2
