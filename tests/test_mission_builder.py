"""Route + Mission -> per-vehicle MAVLink missions: commands, hold times, formation offsets."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarmctl.mission.builder import build_missions, formation_offsets, hold_time_s
from swarmctl.mission.files import MAX_TARGETS, UPLOAD_EXTRA_ITEMS, Mission, load_mission
from swarmctl.mission.geo import geodetic_to_enu
from swarmctl.mission.items import (
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    item_at,
)
from swarmctl.mission.upload import upload_plans
from swarmctl.planner.routes import plan
from vehicles_sim.mission import DEFAULT_CAPACITY

ROOT = Path(__file__).resolve().parents[1]


def test_command_numbers_are_mavlinks() -> None:
    assert (MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_RETURN_TO_LAUNCH) == (22, 16, 20)
    assert MAV_FRAME_GLOBAL_RELATIVE_ALT_INT == 6


def test_item_at_stores_deg_e7() -> None:
    it = item_at(3, MAV_CMD_NAV_WAYPOINT, 47.3977421, 8.5455939, 120.0, param1=4.0)
    assert (it.x, it.y, it.z, it.param1) == (473977421, 85455939, 120.0, 4.0)
    assert it.lat == pytest.approx(47.3977421, abs=1e-12)
    assert (it.frame, it.autocontinue, it.current) == (6, 1, 0)


def test_hold_time_rounds_up_to_whole_seconds() -> None:
    assert [hold_time_s(h) for h in (0.0, 0.2, 1.0, 112.7, -3.0)] == [0.0, 1.0, 1.0, 113.0, 0.0]


def test_formation_offsets() -> None:
    assert formation_offsets("line", 4, 10.0) == [(0, 0), (10, 0), (-10, 0), (20, 0)]
    assert formation_offsets("v", 5, 10.0) == [(0, 0), (10, -10), (-10, -10), (20, -20),
                                               (-20, -20)]
    assert formation_offsets("grid", 5, 10.0) == [(0, 0), (10, 0), (20, 0), (0, -10), (10, -10)]


def test_leader_and_followers() -> None:
    mission = load_mission(ROOT / "missions/demo.yaml")
    route = plan(mission)
    missions = build_missions(route, mission)
    assert [m.sysid for m in missions] == [1, 2, 3, 4]
    o = mission.origin
    offsets = formation_offsets(mission.swarm.formation, 4, mission.swarm.spacing_m)
    for vm, (de, dn) in zip(missions, offsets, strict=True):
        items = vm.items
        assert [it.seq for it in items] == list(range(len(route.stops) + 2))
        assert [it.command for it in items] == [22] + [16] * len(route.stops) + [20]
        assert items[0].z == mission.altitude_m
        e, n, _ = geodetic_to_enu(items[0].lat, items[0].lon, o.alt_m, o.lat, o.lon, o.alt_m)
        assert (e, n) == pytest.approx((de, dn), abs=0.02)
        for it, stop in zip(items[1:-1], route.stops, strict=True):
            e, n, _ = geodetic_to_enu(it.lat, it.lon, o.alt_m, o.lat, o.lon, o.alt_m)
            assert (e, n) == pytest.approx((stop.east_m + de, stop.north_m + dn), abs=0.02)
            assert it.param1 == hold_time_s(stop.hover_s)
    assert any(it.param1 > 0 for it in missions[0].items[1:-1])


def test_the_largest_mission_the_schema_takes_is_the_largest_a_vehicle_stores() -> None:
    """A W = 997 mission used to validate, then every vehicle refused it (NO_SPACE)."""
    mission = load_mission(ROOT / "missions/demo.yaml")
    body = mission.model_dump(exclude_none=True)
    body["planner"] = {**body["planner"], "restarts": 1, "refine": False}
    body["targets"] = [{"id": f"T{i}", "east_m": float(i), "north_m": 0.0, "task_gb": 0.1}
                       for i in range(MAX_TARGETS)]
    largest = Mission.model_validate(body)
    route = plan(largest)
    items = upload_plans(build_missions(route, largest), route, largest)[0].items
    assert len(items) == MAX_TARGETS + UPLOAD_EXTRA_ITEMS == DEFAULT_CAPACITY
    body["targets"].append({"id": "one-more", "east_m": 0.0, "north_m": 5.0, "task_gb": 0.1})
    with pytest.raises(ValueError, match=f"stores at most {DEFAULT_CAPACITY} mission items"):
        Mission.model_validate(body)
