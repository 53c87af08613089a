"""QGC .plan and WPL 110: round trips through our reader and pymavlink's loader; import."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from pymavlink import mavwp

from swarmctl.errors import UserError
from swarmctl.mission.builder import build_missions
from swarmctl.mission.files import load_mission
from swarmctl.mission.plan_files import (
    Home,
    import_route,
    read_qgc_plan,
    read_wpl,
    write_qgc_plan,
    write_wpl,
)
from swarmctl.planner.routes import plan

ROOT = Path(__file__).resolve().parents[1]
HOME = Home(47.397742, 8.545594, 488.0)


@pytest.fixture(scope="module")
def leader():  # type: ignore[no-untyped-def]
    mission = load_mission(ROOT / "missions/paper-w10.yaml")
    route = plan(mission)
    return mission, route, build_missions(route, mission)[0].items


def test_wpl_reads_back_in_pymavlink_with_the_same_coordinates(tmp_path: Path, leader) -> None:
    _, _, items = leader
    path = tmp_path / "m.waypoints"
    write_wpl(path, items, HOME)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(items) + 1
    home = loader.wp(0)
    assert (home.x, home.y, home.z, home.frame) == (HOME.lat, HOME.lon, HOME.alt_m, 0)
    for i, it in enumerate(items, start=1):
        w = loader.wp(i)
        assert (w.seq, w.command, w.frame) == (i, it.command, 3)
        assert round(w.x * 1e7) == it.x and round(w.y * 1e7) == it.y
        assert (w.z, w.param1) == (it.z, it.param1)


def test_wpl_round_trip(tmp_path: Path, leader) -> None:
    _, _, items = leader
    path = tmp_path / "m.waypoints"
    write_wpl(path, items, HOME)
    back = read_wpl(path)
    assert back.home == HOME
    assert back.items == tuple(items)


def test_qgc_plan_round_trip(tmp_path: Path, leader) -> None:
    _, _, items = leader
    path = tmp_path / "m.plan"
    write_qgc_plan(path, items, HOME, 20.0)
    doc = json.loads(path.read_text())
    assert doc["fileType"] == "Plan" and doc["mission"]["plannedHomePosition"] == [
        HOME.lat, HOME.lon, HOME.alt_m]
    assert doc["mission"]["items"][1]["frame"] == 3
    back = read_qgc_plan(path)
    assert back.home == HOME
    assert back.items == tuple(items)


def test_import_plan_gives_the_same_route(tmp_path: Path, leader) -> None:
    mission, route, items = leader
    path = tmp_path / "m.plan"
    write_qgc_plan(path, items, HOME, 20.0)
    imported = import_route(path, mission)
    assert imported.sequence == route.sequence
    assert imported.cost == pytest.approx(route.cost)
    assert imported.distance_m == pytest.approx(route.distance_m, abs=0.1)
    assert imported.method == "imported"


def test_import_refuses_a_waypoint_off_the_targets(tmp_path: Path, leader) -> None:
    mission, _, items = leader
    moved = list(items)
    moved[2] = type(items[2])(**{**items[2].__dict__, "x": items[2].x + 10_000})
    path = tmp_path / "m.waypoints"
    write_wpl(path, moved, HOME)
    with pytest.raises(UserError, match="waypoint 3 is 111 m from"):
        import_route(path, mission)


@pytest.mark.parametrize("text", ["", "QGC WPL 120\n", "QGC WPL 110\n0 1 0 16 0 0\n",
                                  "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tx\t8\t0\t1\n"])
def test_bad_wpl_is_a_user_error(tmp_path: Path, text: str) -> None:
    path = tmp_path / "bad.waypoints"
    path.write_text(text)
    with pytest.raises(UserError, match=str(path)):
        read_wpl(path)


@pytest.mark.parametrize("doc", ["not json", '{"mission": {}}',
                                 '{"mission": {"plannedHomePosition": [1, 2, 3], '
                                 '"items": [{"type": "ComplexItem"}]}}'])
def test_bad_plan_is_a_user_error(tmp_path: Path, doc: str) -> None:
    path = tmp_path / "bad.plan"
    path.write_text(doc)
    with pytest.raises(UserError, match=str(path)):
        read_qgc_plan(path)
