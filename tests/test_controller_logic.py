"""The controller's decisions on scripted vehicles (`scripted_link`): outcomes and their
reasons, time-outs, lost vehicles, the preflight's hold, Ctrl-C, clocks, hooks, exit codes.

No socket is opened, so a flight takes about a second of wall time; what only the real
wire and the vehicle model show is flown over UDP in `test_controller.py`.
"""

from __future__ import annotations

import asyncio
from collections.abc import Sequence
from typing import Any

import pytest
from scripted_link import FAILSAFE_TEXT, Script, ScriptedTransport

from swarmctl.flight.controller import (
    Controller,
    ControllerConfig,
    FlightRecord,
    TargetHook,
    TargetReached,
)
from swarmctl.flight.outcome import HELD
from swarmctl.flight.preflight import Expected
from swarmctl.flight.report import build_report
from swarmctl.flight.run import PARKING_SPACING_M
from swarmctl.mission.builder import build_missions
from swarmctl.mission.files import parse_mission
from swarmctl.mission.flight_energy import flight_energy
from swarmctl.mission.upload import upload_plans
from swarmctl.planner.routes import plan
from vehicles_sim.swarm import GCS_PORT, OFFBOARD_BASE_PORT

MISSION = parse_mission("""
name: scripted
origin: {lat: 47.397742, lon: 8.545594}
altitude_m: 20
speed_mps: 20
swarm: {vehicles: 3, formation: v, spacing_m: 15}
targets:
  - {id: A, east_m: 400.0, north_m: 0.0, task_gb: 3.0}
  - {id: B, east_m: 400.0, north_m: 500.0, task_gb: 1.0}
  - {id: C, east_m: -200.0, north_m: 300.0, task_gb: 0.0}
""")
ROUTE = plan(MISSION)
PLANS = upload_plans(build_missions(ROUTE, MISSION), ROUTE, MISSION)
FLOWN = len(PLANS[0].flown_seqs)
"""Takeoff, three waypoints, the return: 5."""
SPEEDUP = 200.0
CONNECT_S, SILENCE_S = 0.5, 1.0
"""Wall seconds: short, since nothing here waits on a real socket."""


def preflight() -> Expected:
    """What `flight.run` expects: each vehicle at its parking spot, the planned energy."""
    homes = {s: (PARKING_SPACING_M * (s - 1), 0.0)
             for s in range(1, MISSION.swarm.vehicles + 1)}
    return Expected(homes, flight_energy(ROUTE, MISSION).energy_wh)


async def fly(scripts: dict[int, Script] | None = None, hooks: Sequence[TargetHook] = (),
              stop: asyncio.Event | None = None, **config: Any
              ) -> tuple[FlightRecord, dict[str, Any], ScriptedTransport, list[str]]:
    """Fly MISSION on scripted vehicles; (record, report, the vehicles, notified lines)."""
    air = ScriptedTransport(MISSION, scripts, speedup=SPEEDUP)
    n = MISSION.swarm.vehicles
    cfg = ControllerConfig({i + 1: OFFBOARD_BASE_PORT + i for i in range(n)}, GCS_PORT,
                           **{"connect_timeout_s": CONNECT_S, "silence_timeout_s": SILENCE_S,
                              "flight_timeout_s": 20.0, **config})
    lines: list[str] = []
    record = await Controller(MISSION, ROUTE, PLANS, cfg, hooks, lines.append,
                              transport=air).run(stop)
    return record, build_report(record, SPEEDUP), air, lines


def statuses(report: dict[str, Any]) -> dict[str, str]:
    return {s: v["status"] for s, v in report["vehicles"].items()}


async def test_a_clean_flight_completes_and_every_target_reaches_the_hooks() -> None:
    events: list[TargetReached] = []

    async def slow_hook(event: TargetReached) -> None:
        await asyncio.sleep(0.3)  # still running when the last vehicle lands
        events.append(event)

    record, report, air, _ = await fly(hooks=[slow_hook])
    assert statuses(report) == dict.fromkeys(("1", "2", "3"), "completed")
    assert report["outcome"] == {"result": "success", "exit_code": 0, "reasons": []}
    assert sorted(e.target_id for e in events) == sorted(ROUTE.sequence)
    assert [t.target_id for t in record.targets] == list(ROUTE.sequence)
    assert [t.task_gb for t in record.targets] == [s.task_gb for s in ROUTE.stops]
    assert all(sorted(e.positions) == [1, 2, 3] for e in events)
    reached = [t["reached_s"] for t in report["targets"]]
    assert reached == sorted(reached) and reached[0] > 0
    for sysid, vehicle in air.vehicles.items():
        assert vehicle.received == ["upload", "start"], sysid
        assert report["vehicles"][str(sysid)]["items_reached"] == FLOWN


async def test_a_vehicle_that_never_answers_is_reported_and_the_rest_fly() -> None:
    record, report, air, _ = await fly({3: Script(answers=False)})
    assert statuses(report) == {"1": "completed", "2": "completed", "3": "no_answer"}
    assert report["vehicles"]["3"]["reason"] == (
        f"no autopilot heartbeat in {CONNECT_S:g} s on udp 127.0.0.1:{OFFBOARD_BASE_PORT + 2}")
    assert air.vehicles[3].received == []
    assert report["vehicles"]["3"]["items_uploaded"] == 0
    assert report["outcome"]["result"] == "mission_failed"
    assert report["outcome"]["exit_code"] == 1
    assert all(t["reached_s"] is not None for t in report["targets"])


async def test_refused_upload_and_refused_arming_are_refused_and_never_flown() -> None:
    _, report, air, _ = await fly({2: Script(refuse_upload="TOO_MANY_MISSION_ITEMS"),
                                   3: Script(refuse_arm="DENIED")})
    vehicles = report["vehicles"]
    assert statuses(report) == {"1": "completed", "2": "refused", "3": "refused"}
    assert vehicles["2"]["reason"] == "mission refused (TOO_MANY_MISSION_ITEMS)"
    assert vehicles["3"]["reason"] == "arming refused (DENIED)"
    assert air.vehicles[2].received == ["upload"]  # a mission not uploaded is never started
    assert air.vehicles[3].received == ["upload", "start"]
    assert vehicles["2"]["items_reached"] == vehicles["3"]["items_reached"] == 0
    assert report["outcome"]["reasons"] == [
        "vehicle 2: refused (mission refused (TOO_MANY_MISSION_ITEMS))",
        "vehicle 3: refused (arming refused (DENIED))"]


async def test_vehicles_silent_mid_flight_are_lost_at_their_item_and_the_rest_finish() -> None:
    """A follower and the leader go silent: each is lost where it was; the targets the
    leader did not reach fail the mission."""
    _, report, _, _ = await fly({1: Script(silent_after=2), 3: Script(silent_after=3)})
    vehicles = report["vehicles"]
    assert statuses(report) == {"1": "lost", "2": "completed", "3": "lost"}
    for sysid, reached in ((1, 2), (3, 3)):
        row = vehicles[str(sysid)]
        assert row["items_reached"] == reached
        since = float(row["reason"].split()[3])
        assert SILENCE_S <= since < SILENCE_S + 0.5
        assert row["reason"].endswith(f"last at item {PLANS[sysid - 1].flown_seqs[reached - 1]}")
    missed = [t["id"] for t in report["targets"] if t["reached_s"] is None]
    assert missed == list(ROUTE.sequence[1:])
    assert report["outcome"]["reasons"][-1] == (
        f"2 of 3 targets not reached: {', '.join(missed)}")
    assert report["outcome"]["exit_code"] == 1


async def test_a_battery_failsafe_lands_early_and_is_reported_with_its_text() -> None:
    _, report, air, _ = await fly({2: Script(failsafe_after=2)})
    vehicle = report["vehicles"]["2"]
    assert statuses(report) == {"1": "completed", "2": "failsafe", "3": "completed"}
    assert vehicle["reason"] == vehicle["failsafe"] == FAILSAFE_TEXT
    assert vehicle["items_reached"] == 2 and vehicle["flight_time_s"] is not None
    assert air.vehicles[2].received == ["upload", "start"]  # home on its own, not sent
    assert report["outcome"]["result"] == "mission_failed"


async def test_a_lost_last_item_reached_is_waited_for_and_the_vehicle_completes() -> None:
    """The last MISSION_ITEM_REACHED lost: the landing is heard before the MISSION_CURRENT
    that shows the mission complete, and the controller waits for it."""
    last = PLANS[1].flown_seqs[-1]
    _, report, _, _ = await fly({2: Script(unreported=frozenset({last}))})
    assert statuses(report) == dict.fromkeys(("1", "2", "3"), "completed")
    assert report["vehicles"]["2"]["reached_inferred"] == 1


async def test_a_start_whose_acknowledgement_is_lost_counts_when_the_vehicle_flies() -> None:
    record, report, _, lines = await fly({1: Script(start_unacked=True)})
    assert statuses(report) == dict.fromkeys(("1", "2", "3"), "completed")
    assert ("vehicle 1: start not acknowledged (mission start refused (TIMEOUT)), but it "
            "flies") in lines
    leader = record.states[1]
    assert record.start_sim_s == leader.took_off_s is not None  # time 0, with no ack
    assert all(t["reached_s"] > 0 for t in report["targets"])


async def test_a_vehicle_still_flying_at_the_flight_timeout_is_timed_out() -> None:
    _, report, _, _ = await fly({3: Script(stuck_after=2)}, flight_timeout_s=1.0)
    assert statuses(report) == {"1": "completed", "2": "completed", "3": "timeout"}
    assert report["vehicles"]["3"]["reason"] == "still flying after 1 s wall"
    assert report["outcome"]["exit_code"] == 1


async def test_a_stop_sends_the_airborne_home_and_waits_for_them_to_land() -> None:
    stop = asyncio.Event()

    async def stop_at_first_target(event: TargetReached) -> None:
        stop.set()

    record, report, air, lines = await fly({3: Script(answers=False)},
                                           hooks=[stop_at_first_target], stop=stop)
    assert record.interrupted and report["interrupted"] is True
    assert "interrupted: returning 2 vehicles to launch" in lines
    for sysid in (1, 2):
        row = report["vehicles"][str(sysid)]
        assert air.vehicles[sysid].received == ["upload", "start", "rtl"]
        assert row["status"] == "interrupted" and row["reason"].endswith(", landed")
        assert row["failsafe"] is None  # an RTL it was sent is no failsafe
        assert 0 < row["items_reached"] < FLOWN
    assert report["vehicles"]["3"]["status"] == "no_answer"
    assert report["outcome"]["result"] == "interrupted"
    assert report["outcome"]["exit_code"] == 130


async def test_a_battery_short_of_the_flight_holds_the_swarm_unless_forced() -> None:
    need = flight_energy(ROUTE, MISSION).energy_wh
    low = {2: Script(battery_pct=21.0)}
    record, report, air, _ = await fly(low, preflight=preflight())
    assert statuses(report) == dict.fromkeys(("1", "2", "3"), "preflight")
    assert report["vehicles"]["1"]["reason"] == report["vehicles"]["3"]["reason"] == HELD
    [why] = record.preflight[2]
    assert why.startswith("battery 21 %: the flight needs about") and f"{need:,.1f} Wh" in why
    assert all(v.received == [] for v in air.vehicles.values())  # nothing uploaded or armed
    assert report["outcome"] == {"result": "preflight_refused", "exit_code": 3,
                                 "reasons": [f"vehicle 2: preflight ({why})"]}
    record, report, air, _ = await fly(low, preflight=preflight(), force=True)
    assert record.forced and record.preflight == {2: [why]}
    assert statuses(report) == dict.fromkeys(("1", "2", "3"), "completed")


async def test_an_autopilot_the_mission_does_not_fly_fails_the_preflight() -> None:
    record, report, air, _ = await fly({4: Script()}, preflight=preflight())
    assert record.preflight == {4: ["answers, but the mission flies 3 vehicles (sysids 1-3)"]}
    assert statuses(report) == dict.fromkeys(("1", "2", "3"), "preflight")
    assert report["outcome"]["exit_code"] == 3
    assert not any(v.received for v in air.vehicles.values())


async def test_signing_vehicles_and_no_key_are_held_before_any_command() -> None:
    signing = {s: Script(signs=True) for s in (1, 2)}
    record, report, air, _ = await fly(signing, preflight=preflight())
    why = "signs its MAVLink 2 frames, and this run has no signing key (--signing-key)"
    assert record.preflight == {1: [why], 2: [why]}
    assert statuses(report) == dict.fromkeys(("1", "2", "3"), "preflight")
    assert report["vehicles"]["3"]["reason"] == HELD
    assert report["outcome"]["exit_code"] == 3
    assert not any(v.received for v in air.vehicles.values())


async def test_vehicles_on_clocks_of_their_own_are_timed_on_the_leaders() -> None:
    """Vehicle processes start their clocks apart (issue 15: `duration_s` read 3 912 s
    against 3 230 s in-process). Here the followers' clocks run 100 simulated s ahead and
    land with the leader, so the flight lasts as long as the leader's own."""
    record, report, _, _ = await fly({s: Script(clock_s=100.0) for s in (2, 3)})
    assert statuses(report) == dict.fromkeys(("1", "2", "3"), "completed")
    assert record.clock_offsets_s[1] == 0.0
    assert record.clock_offsets_s[2] == pytest.approx(-100.0, abs=5.0)
    assert record.clock_offsets_s[3] == pytest.approx(-100.0, abs=5.0)
    leader = record.states[1]
    assert leader.landed_s is not None and record.start_sim_s is not None
    assert report["duration_s"] == pytest.approx(leader.landed_s - record.start_sim_s, abs=5.0)
