"""End-to-end flights through real UDP MAVLink: the controller, MAVSDK and simulated vehicles.

Each test flies a small mission at a high speed-up and checks what the report says against
the plan, the vehicle model's own truth, and Eq. 17: what only the real wire and the vehicle
model show (MAVSDK's transfers and retries, loss, physics, the tlog). The controller's
decisions (outcomes, time-outs, the preflight's hold, clocks) are tested on scripted
vehicles in `test_controller_logic.py`.
"""

from __future__ import annotations

import math

import pytest
from conftest import free_udp_port_block
from pymavlink import mavutil

from policies.system_model import RotorcraftParams, propulsion_power
from swarmctl.flight.controller import Controller, ControllerConfig, TargetReached
from swarmctl.flight.report import build_report
from swarmctl.mission.builder import build_missions, hold_time_s
from swarmctl.mission.files import parse_mission
from swarmctl.mission.upload import upload_plans
from swarmctl.planner.routes import plan
from vehicles_sim.faults import FaultSpec
from vehicles_sim.params import SPECS_BY_NAME
from vehicles_sim.swarm import Swarm, SwarmConfig

pytestmark = pytest.mark.slow

ALT_M, SPEED = 20.0, 20.0
CLIMB = SPECS_BY_NAME["WPNAV_SPEED_UP"].default_si
DESCENT = SPECS_BY_NAME["WPNAV_SPEED_DN"].default_si


def small_mission(vehicles: int) -> object:
    return parse_mission(f"""
name: small
origin: {{lat: 47.397742, lon: 8.545594}}
altitude_m: {ALT_M}
speed_mps: {SPEED}
swarm: {{vehicles: {vehicles}, formation: v, spacing_m: 15}}
planner: {{processing_rate_gb_per_min: 10}}
targets:
  - {{id: A, east_m: 400.0, north_m: 0.0, task_gb: 3.0}}
  - {{id: B, east_m: 400.0, north_m: 500.0, task_gb: 1.0}}
  - {{id: C, east_m: -200.0, north_m: 300.0, task_gb: 0.0}}
""")


async def fly(mission, swarm, speedup, hooks=(), tlog=None):
    """Fly `mission` over real UDP with one in-process Swarm (SwarmConfig fields in
    `swarm`); return the route, record, report and the vehicles' truth."""
    route = plan(mission)
    plans = upload_plans(build_missions(route, mission), route, mission)
    n = mission.swarm.vehicles
    base = free_udp_port_block(n + 1)
    o = mission.origin
    cfg = ControllerConfig({i + 1: base + i for i in range(n)}, base + n, tlog=tlog,
                           connect_timeout_s=5.0, flight_timeout_s=60.0)
    with Swarm(SwarmConfig(vehicles=n, speedup=speedup, home=(o.lat, o.lon, o.alt_m),
                           offboard_base_port=base, gcs_port=base + n, listen_base_port=0,
                           **swarm)) as vehicles:
        record = await Controller(mission, route, plans, cfg, hooks).run()
        truths = {r.sysid: r for r in vehicles.reports()}
    return route, record, build_report(record, speedup), truths


async def test_small_mission_flies_as_planned(tmp_path) -> None:
    mission = small_mission(3)
    events: list[TargetReached] = []

    async def hook(event: TargetReached) -> None:
        events.append(event)

    route, record, report, truth = await fly(mission, {}, speedup=100.0, hooks=[hook],
                                             tlog=tmp_path / "flight.tlog")
    assert {s: v["status"] for s, v in report["vehicles"].items()} == dict.fromkeys(
        ("1", "2", "3"), "completed")
    assert [t["id"] for t in report["targets"]] == list(route.sequence)
    assert [e.target_id for e in events] == list(route.sequence)
    assert all(sorted(e.positions) == [1, 2, 3] for e in events)
    assert [e.task_gb for e in events] == [s.task_gb for s in route.stops]

    expected, t = [], ALT_M / CLIMB
    for leg, stop in zip(route.legs, route.stops, strict=False):
        t += leg.t_next_s
        expected.append(t)
        t += hold_time_s(stop.hover_s)
    reached = [tgt["reached_s"] for tgt in report["targets"]]
    # The vehicles report on ticks of 25 ms wall, 2.5 simulated s at speed-up 100, and the
    # ground dates a report when it arrives: two ticks of slack (3 s failed once in a fresh
    # clone, at 3.06 s, on a busy 2-core host).
    assert reached == pytest.approx(expected, abs=2 * SwarmConfig.tick_s * 100.0)
    assert report["flown_over_planned"] == pytest.approx(1.0, abs=0.01)

    rotor = RotorcraftParams()
    airborne = t + route.legs[-1].t_next_s + ALT_M / DESCENT
    assert report["duration_s"] == pytest.approx(airborne, abs=6.0)
    for sysid, row in report["vehicles"].items():
        model = truth[int(sysid)]
        assert row["items_reached"] == row["items_to_reach"] == 5
        assert row["items_uploaded"] == 7
        assert row["distance_m"] == pytest.approx(model.distance_m - 2 * ALT_M, rel=0.01)
        cruise_s = row["distance_m"] / SPEED
        eq6 = (propulsion_power(SPEED, rotor) * cruise_s
               + propulsion_power(0.0, rotor) * (airborne - cruise_s))
        assert row["energy_j"] == pytest.approx(eq6, rel=0.015)
        assert row["energy_j"] == pytest.approx(model.energy_j, abs=100.0)
        assert row["battery_end_pct"] == round(model.battery_pct)
        assert row["failsafe"] is None

    log = mavutil.mavlink_connection(str(tmp_path / "flight.tlog"))
    seen = []
    while (msg := log.recv_match(type="MISSION_ITEM_REACHED")) is not None:
        if msg.get_srcSystem() == 1:
            seen.append(msg.seq)
    assert seen == [1, 3, 4, 5, 6]


async def test_mission_completes_under_20_percent_loss_each_way() -> None:
    mission = small_mission(3)
    faults = FaultSpec(drop_in=0.2, drop_out=0.2, seed=7)
    route, _, report, truth = await fly(
        mission, {"faults": faults, "request_timeout_s": 0.3}, speedup=100.0)
    assert {v["status"] for v in report["vehicles"].values()} == {"completed"}, report["vehicles"]
    assert all(r.mission_state == "COMPLETE" for r in truth.values())
    reached = [t["reached_s"] for t in report["targets"]]
    assert None not in reached and reached == sorted(reached)
    assert report["flown_over_planned"] == pytest.approx(1.0, abs=0.03)
    assert not math.isnan(report["duration_s"])
