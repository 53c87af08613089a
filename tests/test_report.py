"""report.json from a flight record: exact values from hand-set ground knowledge (pure)."""

from __future__ import annotations

from swarmctl.flight.controller import FlightRecord, TargetReached, VehicleOutcome
from swarmctl.flight.report import build_report
from swarmctl.flight.state import Reached, VehicleState
from swarmctl.mission.builder import build_missions
from swarmctl.mission.files import parse_mission
from swarmctl.mission.upload import upload_plans
from swarmctl.planner.routes import plan

MISSION = parse_mission("""
name: report-test
origin: {lat: 47.397742, lon: 8.545594}
altitude_m: 20
speed_mps: 10
swarm: {vehicles: 2, formation: line, spacing_m: 10}
targets:
  - {id: A, east_m: 300.0, north_m: 400.0, task_gb: 1.0}
""")


def test_report_fields_times_and_outcomes() -> None:
    route = plan(MISSION)
    assert route.distance_m == 1000.0
    plans = upload_plans(build_missions(route, MISSION), route, MISSION)
    o = MISSION.origin
    states = {p.sysid: VehicleState(p.sysid, (o.lat, o.lon, o.alt_m), p.flown_seqs)
              for p in plans}
    leader = states[1]
    leader.ground_distance_m, leader.energy_j, leader.battery_pct = 990.0, 45_000.0, 88.0
    leader.took_off_s, leader.landed_s = 101.0, 268.0
    leader.reached = {s: Reached(1, s, 100.0 + s) for s in plans[0].flown_seqs}
    record = FlightRecord(MISSION, route, plans, states,
                          outcomes={1: VehicleOutcome(1, "completed"),
                                    2: VehicleOutcome(2, "refused", "mission refused (DENIED)")},
                          upload_s={1: 0.004}, upload_wall_s=0.006,
                          targets=[TargetReached("A", 1.0, 3, 153.5, 0.6, {})],
                          start_sim_s=100.0, wall_s=3.25)
    report = build_report(record, speedup=50.0)
    assert report["mission"] == "report-test" and report["speedup"] == 50.0
    assert report["planned_distance_m"] == 1000.0
    assert report["flown_distance_m"] == 990.0 and report["flown_over_planned"] == 0.99
    assert report["duration_s"] == 168.0
    # 1 GB at 10 GB/min takes 6 s, less than the 50 s leg home: no hold (C8)
    assert report["targets"] == [{"id": "A", "task_gb": 1.0, "reached_s": 53.5, "hold_s": 0.0}]
    one, two = report["vehicles"]["1"], report["vehicles"]["2"]
    assert one["items_uploaded"] == 5 and one["items_reached"] == one["items_to_reach"] == 3
    assert (one["energy_j"], one["battery_end_pct"], one["flight_time_s"]) == (45_000.0, 88.0,
                                                                                167.0)
    assert one["status"] == "completed" and one["failsafe"] is None
    assert two["status"] == "refused" and two["reason"] == "mission refused (DENIED)"
    assert two["items_uploaded"] == 0 and two["items_reached"] == 0
    assert two["formation_offset_m"] == [10.0, 0.0]
    assert "dnn" not in report
