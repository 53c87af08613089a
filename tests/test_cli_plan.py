"""`swarmctl plan`, `missions generate` and `bench planner` through the real entry point."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from swarmctl.cli import main
from swarmctl.mission.files import load_mission
from vehicles_sim.swarm import DEFAULT_HOME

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
    # Header, home, takeoff, the speed item `run` uploads, n waypoints, return to launch.
    lines = (tmp_path / "mission.waypoints").read_text().splitlines()
    assert len(lines) == n + 5
    speed = load_mission(ROOT / "missions" / name).speed_mps
    assert lines[3].split("\t")[3:6] == ["178", "1", f"{speed:g}"]
    qgc = json.loads((tmp_path / "mission.plan").read_text())["mission"]
    assert qgc["globalPlanAltitudeMode"] == 1
    assert [it["params"][1] for it in qgc["items"] if it["command"] == 178] == [speed]
    # The planned home stands where `swarmctl sim` homes its vehicles, altitude included.
    assert qgc["plannedHomePosition"] == pytest.approx(list(DEFAULT_HOME), abs=1e-7)
    assert [float(c) for c in lines[1].split("\t")[8:11]] == pytest.approx(list(DEFAULT_HOME))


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
    """Issue 18: every method against LKH-3 on the same instances, mean and worst instance."""
    assert main(["bench", "planner", "--sizes", "8", "--instances", "2", "--reference-s",
                 "0.05", "--lkh-runs", "2", "--seed0", "40", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["targets"] for r in rows] == [8]
    row = rows[0]
    names = {"greedy", "alg1", "alg1+ils", "best", "reference", "lkh-3"}
    for key in ("cost", "gap_cost_pct", "worst_gap_cost_pct", "worst_seed", "ms_per_plan",
                "cpu_ms_per_plan", "time_vs_lkh", "reduction_pct", "gap_distance_pct"):
        assert set(row[key]) == names, key
    assert row["seeds"] == [40, 41] and row["lkh_runs"] == 2 and row["reference_s"] == 0.05
    assert row["reduction_pct"]["greedy"] == 0.0
    assert row["gap_cost_pct"]["lkh-3"] == 0.0 and row["time_vs_lkh"]["lkh-3"] == 1.0
    assert row["cost"]["alg1+ils"] <= row["cost"]["alg1"]
    for m in names:
        assert row["worst_gap_cost_pct"][m] >= row["gap_cost_pct"][m] - 1e-9
        assert row["worst_seed"][m] in row["seeds"]


def test_plan_with_method_best_from_the_mission_file(tmp_path: Path) -> None:
    """Issue 18: `method: best` in the planner section; the plan says which method made it."""
    text = (ROOT / "missions" / "paper-w20.yaml").read_text()
    assert 'method: "randomized-greedy"' in text and "time_limit_s: 2.0" in text
    mission = tmp_path / "best.yaml"
    mission.write_text(text.replace('method: "randomized-greedy"', "method: best")
                       .replace("time_limit_s: 2.0", "time_limit_s: 0.3"))
    assert load_mission(mission).planner.method == "best"
    assert main(["plan", str(mission), "--out", str(tmp_path / "out")]) == 0
    doc = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert doc["method"] == "best"
    assert main(["plan", str(ROOT / "missions" / "paper-w20.yaml"), "--out",
                 str(tmp_path / "default")]) == 0
    default = json.loads((tmp_path / "default" / "plan.json").read_text())
    assert default["method"] == "randomized-greedy" and doc["cost"] <= default["cost"] + 1e-6


def test_bench_planner_bad_sizes() -> None:
    assert main(["bench", "planner", "--sizes", "ten"]) == 2


HOSTILE = """\
name: 'a[/]b $\\undefinedmacro{x}$ [bold]'
origin: {lat: 47.397742, lon: 8.545594}
altitude_m: 20
speed_mps: 20
swarm: {vehicles: 3, formation: line, spacing_m: 10}
targets:
  - {id: "[/]", east_m: 200.0, north_m: 0.0, task_gb: 2.0}
  - {id: "$x^$", east_m: 200.0, north_m: 200.0, task_gb: 1.0}
"""


def test_markup_and_mathtext_in_user_text_are_printed_and_drawn_as_text(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 17, case 9: `[/]` in a mission name, target id or file name raised rich's
    MarkupError, and `$\\undefinedmacro{x}$` in a mission name crashed matplotlib."""
    mission = tmp_path / "m.yaml"
    mission.write_text(HOSTILE)
    assert main(["validate", str(mission)]) == 0
    assert "a[/]b $\\undefinedmacro{x}$ [bold]" in " ".join(capsys.readouterr().out.split())
    assert main(["plan", str(mission), "--out", str(tmp_path / "out")]) == 0
    assert "$x^$" in capsys.readouterr().out  # the target id, in the legs table
    assert (tmp_path / "out" / "route.png").stat().st_size > 10_000
    assert main(["validate", str(tmp_path / "[/]missing.yaml")]) == 2
    assert "[/]missing.yaml" in capsys.readouterr().err


def test_a_failing_write_leaves_the_old_outputs_whole(tmp_path: Path) -> None:
    """Issue 17, case 10: a failure used to leave a new plan.json beside an old route.png.
    Here the second plan's fitness is not a number, which JSON cannot hold: nothing of it
    may reach the directory."""
    import dataclasses
    import math

    from swarmctl.mission.files import load_mission
    from swarmctl.mission.plan_outputs import write_plan_outputs
    from swarmctl.planner.routes import plan

    mission = load_mission(ROOT / "missions" / "demo.yaml")
    route, greedy = plan(mission), plan(mission, "greedy")
    write_plan_outputs(tmp_path, mission, route, greedy, 0.1)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    broken = dataclasses.replace(route, cost=math.inf)
    with pytest.raises(ValueError, match="JSON"):
        write_plan_outputs(tmp_path, mission, broken, greedy, 0.2)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_a_flight_no_vehicle_could_finish_is_flagged(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 17, case 10: the paper's W = 50 route is about 576 Wh of flight, and the
    vehicles' default 100 Wh battery turns home at 20 %. It is still planned, and said."""
    from swarmctl.mission.files import load_mission
    from swarmctl.mission.flight_energy import flight_energy
    from swarmctl.planner.routes import plan

    assert main(["plan", str(ROOT / "missions" / "paper-w50.yaml"), "--out", str(tmp_path)]) == 0
    said = " ".join(capsys.readouterr().out.split())
    assert "warning: the planned flight needs about" in said and "no vehicle would finish" in said
    energy = json.loads((tmp_path / "plan.json").read_text())["flight_energy"]
    assert not energy["feasible"] and energy["energy_wh"] > 0.8 * energy["battery_wh"]
    mission = load_mission(ROOT / "missions" / "paper-w50.yaml")
    big = flight_energy(plan(mission), mission, battery_wh=2000.0)
    assert big.feasible and big.warning() is None
    assert big.energy_wh == pytest.approx(energy["energy_wh"])
    assert main(["plan", str(ROOT / "missions" / "demo.yaml"), "--out", str(tmp_path)]) == 0
    assert "warning" not in capsys.readouterr().out


def test_a_report_file_is_replaced_whole_or_not_at_all(tmp_path: Path) -> None:
    """Issue 17, what to build 4: a writer that fails half way leaves the old file."""
    from swarmctl.atomic import replace_atomically

    target = tmp_path / "report.json"
    target.write_text("old\n")

    def half(tmp: Path) -> None:
        tmp.write_text("new, half wri")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="No space"):
        replace_atomically(target, half)
    assert target.read_text() == "old\n" and sorted(tmp_path.iterdir()) == [target]
    replace_atomically(target, lambda tmp: tmp.write_text("new\n"))
    assert target.read_text() == "new\n" and sorted(tmp_path.iterdir()) == [target]


def table_rows(text: str) -> list[list[str]]:
    """The body rows of a rich table as cell texts (box-drawing lines and header left out)."""
    return [[c.strip() for c in line.strip()[1:-1].split("│")]
            for line in text.splitlines() if line.startswith("│")]


def test_plan_table_has_one_row_per_target_in_visit_order(tmp_path: Path) -> None:
    out = tmp_path / ("a-long-output-directory-name-" * 3)
    res = subprocess.run([sys.executable, "-m", "swarmctl", "plan", "missions/demo.yaml",
                          "--out", str(out)], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    doc = json.loads((out / "plan.json").read_text())
    rows = table_rows(res.stdout)
    stops, legs = doc["stops"], doc["legs"]
    assert [r[1] for r in rows] == [*doc["sequence"], "origin"]
    assert [r[2] for r in rows] == ["origin", *doc["sequence"]]
    for i, (row, stop, arrive, leave) in enumerate(zip(rows, stops, legs, legs[1:],
                                                       strict=False), start=1):
        assert row[0] == str(i)
        assert float(row[3].replace(",", "")) == pytest.approx(arrive["distance_m"], abs=0.5)
        assert float(row[5]) == pytest.approx(stop["task_gb"], abs=0.05)
        assert float(row[6]) == pytest.approx(leave["t_q_s"], abs=0.05)
        assert float(row[7]) == pytest.approx(stop["hover_s"], abs=0.05)
    assert rows[-1][5:] == ["", "", ""]
    # Piped, the paths are not wrapped: one line names all four files.
    wrote = [line for line in res.stdout.splitlines() if line.startswith("wrote ")]
    assert wrote == ["wrote " + ", ".join(str(out / f) for f in (
        "plan.json", "route.png", "mission.plan", "mission.waypoints"))]


def test_plan_json_is_plan_json_and_the_files(tmp_path: Path) -> None:
    res = subprocess.run([sys.executable, "-m", "swarmctl", "plan", "missions/paper-w10.yaml",
                          "--out", str(tmp_path), "--json"], capture_output=True, text=True,
                         cwd=ROOT)
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    files = doc.pop("files")
    assert files == [str(tmp_path / f) for f in (
        "plan.json", "route.png", "mission.plan", "mission.waypoints")]
    assert doc == json.loads((tmp_path / "plan.json").read_text())
    assert "warning" in res.stderr and not doc["flight_energy"]["feasible"]
