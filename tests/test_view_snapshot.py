"""The browser view's data endpoint without a browser: exact values from a hand-built run."""

from __future__ import annotations

import json
import time
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from swarmctl.flight.controller import FlightRecord, VehicleOutcome
from swarmctl.flight.state import VehicleState
from swarmctl.mission.builder import build_missions
from swarmctl.mission.files import load_mission
from swarmctl.mission.geo import enu_to_geodetic
from swarmctl.mission.route import Route, Stop
from swarmctl.mission.upload import upload_plans
from swarmctl.view.live import LiveSource
from swarmctl.view.snapshot import RunState, snapshot
from tests.mission_texts import two_vehicles

MISSION = two_vehicles("view <b>small</b> & co")
AUTO = 3
"""ArduCopter's AUTO custom mode."""


def _msg(m: mavlink.MAVLink_message, sysid: int) -> mavlink.MAVLink_message:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    return mav.decode(bytearray(m.pack(mav)))


def _pos(sysid: int, t_s: float, east: float, north: float, up: float,
         hdg_cdeg: int = 65535) -> mavlink.MAVLink_message:
    lat, lon, _ = enu_to_geodetic(east, north, 0.0, 47.397742, 8.545594, 0.0)
    return _msg(mavlink.MAVLink_global_position_int_message(
        round(t_s * 1000), round(lat * 1e7), round(lon * 1e7), 0, round(up * 1000), 0, 0, 0,
        hdg_cdeg), sysid)


def _record(tmp_path: Path) -> FlightRecord:
    path = tmp_path / "m.yaml"
    path.write_text(MISSION)
    mission = load_mission(path)
    route = Route(mission.name, "hand", 0, (Stop("A", 300.0, 0.0, 2.0, 12.0),
                                            Stop("B", 300.0, 300.0, 1.0, 6.0)), (), 0.0, 0.0)
    plans = upload_plans(build_missions(route, mission), route, mission)
    states = {p.sysid: VehicleState(p.sysid, (47.397742, 8.545594, 0.0), p.flown_seqs,
                                    {seq: (e, n) for seq, e, n in p.waypoints}) for p in plans}
    for state in states.values():
        state.started = True
    return FlightRecord(mission, route, plans, states)


def _fly_leader(record: FlightRecord) -> None:
    """Speed-up 100 (sim 100 s -> 150 s in 0.5 s wall); start at 150; target A at 180."""
    lead = record.states[1]
    lead.feed(_pos(1, 100.0, 0, 0, 0), 10.0)
    lead.feed(_pos(1, 150.0, 0, 0, 0), 10.5)
    record.start_sim_s = 150.0
    lead.feed(_pos(1, 160.0, 100, 0, 20), 10.6)
    lead.feed(_msg(mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
        mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, AUTO,
        mavlink.MAV_STATE_ACTIVE, 3), 1), 10.6)
    lead.feed(_pos(1, 170.0, 200, 0, 20, hdg_cdeg=9000), 10.7)
    lead.feed(_msg(mavlink.MAVLink_mission_current_message(3, 6, 0, 0), 1), 10.7)
    lead.feed(_msg(mavlink.MAVLink_mission_item_reached_message(3), 1), 10.8)
    lead.feed(_msg(mavlink.MAVLink_sys_status_message(
        0, 0, 0, 0, 12000, 0, 87, 0, 0, 0, 0, 0, 0), 1), 10.8)


DNN = {
    "run": "r", "model": "yolov5s@320", "policy": "gdm-maddpg-demo", "learned_policy": True,
    "not_learned_reason": None, "tasks": 2, "completed": 1, "reassigned": 1, "lost": 1,
    "lost_tasks": [{"task": "A/1", "reason": "no live follower left to re-plan it on"}],
    "rejected_results": 0, "aoi_model_mean_s": 0.0123, "completion_model": 0.5,
    "energy_model_j": 3.0, "utility_model_mean": 0.4, "latency_wall_mean_s": 0.25,
    "policy_versions": {"0": 1, "1": 1},
    "vehicle_events": [{"vehicle": 1, "event": "left", "at": 1.0}],
    "per_task": [
        {"task": "A/0", "target": "A", "policy_version": 0,
         "plan": {"uavs": [0, 1], "split_points": [4, 24]},
         "ran": {"uavs": [0, 1], "split_points": [4, 24]}, "reassigned": 0,
         "status": "completed", "deadline_model_s": 0.5, "aoi_model_s": 0.0123,
         "completed_model": True, "energy_model_j": 2.0, "utility_model": 0.6,
         "latency_wall_s": 0.25},
        {"task": "A/1", "target": "A", "policy_version": 1,
         "plan": {"uavs": [1], "split_points": [24]},
         "ran": {"uavs": [], "split_points": []}, "reassigned": 1, "status": "lost",
         "deadline_model_s": 0.5, "aoi_model_s": 0.7, "completed_model": False,
         "energy_model_j": 1.0, "utility_model": 0.2, "latency_wall_s": None},
    ],
}


def test_snapshot_of_a_hand_built_run(tmp_path: Path) -> None:
    record = _record(tmp_path)
    _fly_leader(record)
    record.states[2].feed(_pos(2, 100.0, 10.0, 0, 0), 4.0)
    record.outcomes[2] = VehicleOutcome(2, "lost", "no MAVLink for 5.0 s, last at item 0")
    doc = snapshot(RunState.of(record), DNN, now=11.0)
    json.dumps(doc, allow_nan=False)  # what the server sends
    assert doc["mission"] == "view <b>small</b> & co"  # raw: the page escapes it
    assert (doc["state"], doc["t_s"]) == ("flying", 50.0)  # 170 + 0.3 s x 100 - 150
    assert doc["route"]["stops"] == [
        {"id": "A", "order": 1, "east_m": 300.0, "north_m": 0.0, "task_gb": 2.0,
         "reached_s": 30.0},
        {"id": "B", "order": 2, "east_m": 300.0, "north_m": 300.0, "task_gb": 1.0,
         "reached_s": None}]
    assert doc["progress"] == {"targets_reached": 1, "targets": 2, "items_reached": 2,
                               "items": 8, "vehicles_done": 0, "vehicles_lost": 1}
    lead, follower = doc["vehicles"]
    assert {k: lead[k] for k in lead if k != "track"} == {
        "sysid": 1, "role": "leader", "east_m": 300.0, "north_m": 0.0, "up_m": 20.0,
        "heading_deg": 90.0, "mode": "AUTO", "armed": True, "battery_pct": 87.0,
        "link": "ok", "heard_ago_s": 0.2, "bus": "up", "status": "flying", "reason": None,
        "failsafe": None, "lost": False, "target": "A", "items_reached": 2, "items": 4}
    assert lead["track"] == [[0, 0], [0, 0], [100, 0], [200, 0], [300, 0]]  # to the metre
    assert (follower["link"], follower["heard_ago_s"], follower["bus"], follower["lost"],
            follower["status"], follower["east_m"]) == ("lost", 7.0, "down", True, "lost", 10.0)
    dnn = doc["dnn"]
    first, second = dnn["rows"]
    assert first["stages"] == [{"sysid": 1, "first": 0, "last": 4},
                               {"sysid": 2, "first": 4, "last": 24}]
    assert (first["aoi_model_s"], first["latency_wall_s"], first["status"]) == (
        0.0123, 0.25, "completed")
    assert (second["stages"], second["planned"], second["status"], second["reassigned"]) == (
        [], [{"sysid": 2, "first": 0, "last": 24}], "lost", 1)
    assert dnn["swaps"] == [{"task": "A/1", "from": 0, "to": 1}]
    assert (dnn["policy"], dnn["policy_version"], dnn["lost"]) == ("gdm-maddpg-demo", 1, 1)


def test_link_goes_stale_then_lost_before_the_controller_says_so(tmp_path: Path) -> None:
    record = _record(tmp_path)
    _fly_leader(record)
    links = [snapshot(RunState.of(record), None, now)["vehicles"][0]["link"]
             for now in (11.0, 13.0, 16.5)]
    assert links == ["ok", "stale", "lost"]
    doc = snapshot(RunState.of(record), None, 16.5)
    assert doc["dnn"] is None and doc["vehicles"][0]["bus"] is None
    assert doc["progress"]["vehicles_lost"] == 1


def test_track_is_thinned_but_keeps_its_ends(tmp_path: Path) -> None:
    record = _record(tmp_path)
    lead = record.states[1]
    for i in range(1000):
        lead.feed(_pos(1, float(i), float(i), 0.0, 0.0), i / 100)
    track = snapshot(RunState.of(record), None, 10.0)["vehicles"][0]["track"]
    assert len(track) == 112  # every 9th of 1000 points: 0, 9, ..., 999
    assert track[0] == [0, 0] and track[-1] == [999, 0]


def test_not_started_run_is_waiting_with_nothing_heard(tmp_path: Path) -> None:
    record = _record(tmp_path)
    for state in record.states.values():
        state.started = False
    doc = snapshot(RunState.of(record), None, 1.0)
    assert (doc["state"], doc["t_s"]) == ("waiting", None)
    assert [(v["link"], v["status"], v["east_m"]) for v in doc["vehicles"]] == [
        ("none", "waiting", None), ("none", "waiting", None)]
    assert snapshot(RunState.of(record), None, 1.0, ended=True)["state"] == "ended"


def test_live_json_reuses_the_servers_snapshot_while_it_is_fresh(tmp_path: Path) -> None:
    """With a page open the server builds a snapshot every period; live.json (`recent`)
    takes that one instead of building its own, unless it is older than asked or the run
    has ended since."""
    source = LiveSource()
    assert source.recent() is None  # no flight yet
    source.record = _record(tmp_path)
    served = source()
    assert served is not None and served["state"] == "flying"
    assert source.recent(max_age_s=60.0) is served
    source.ended = True
    ended = source.recent(max_age_s=60.0)
    assert ended is not served and ended is not None and ended["state"] == "ended"
    time.sleep(0.02)
    assert source.recent(max_age_s=0.01) is not ended
