"""The preflight check and the run outcome, pure: every reason a vehicle is held, and the
exit code each kind of run ends with, computed by hand."""

from __future__ import annotations

import pytest

from swarmctl.flight.outcome import HELD, outcome
from swarmctl.flight.preflight import Battery, Expected, problems
from swarmctl.flight.state import TrackPoint, VehicleState

ORIGIN = (47.397742, 8.545594, 488.0)
BATTERY = Battery(capacity_wh=100.0, failsafe_pct=20.0)
EXPECTED = Expected({1: (0.0, 0.0), 2: (5.0, 0.0)}, energy_wh=30.1)


def ready(sysid: int, east_m: float, **fields: object) -> VehicleState:
    state = VehicleState(sysid, ORIGIN, battery_pct=100.0, gps_fix=3)
    state.track.append(TrackPoint(1.0, east_m, 0.0, 0.0))
    for name, value in fields.items():
        setattr(state, name, value)
    return state


def check(states: dict[int, VehicleState], answered: set[int] | None = None,
          batteries: dict[int, Battery | None] | None = None,
          strangers: frozenset[int] = frozenset()) -> dict[int, list[str]]:
    return problems(EXPECTED, states, set(states) if answered is None else answered,
                    batteries or dict.fromkeys(states, BATTERY), set(strangers))


def test_a_ready_swarm_passes() -> None:
    assert check({1: ready(1, 0.0), 2: ready(2, 5.0)}) == {}


def test_a_missing_vehicle_and_a_stranger_are_named() -> None:
    states = {1: ready(1, 0.0), 2: ready(2, 5.0)}
    assert check(states, answered={1}, strangers=frozenset({3})) == {
        2: ["no autopilot heartbeat"],
        3: ["answers, but the mission flies 2 vehicles (sysids 1-2)"]}


def test_the_charge_must_cover_the_flight_above_the_failsafe() -> None:
    # 30.1 Wh of 100 Wh is 30.1 %: from 50 % the flight ends at 19.9 %, below 20 %.
    low = check({1: ready(1, 0.0, battery_pct=50.0), 2: ready(2, 5.0, battery_pct=51.0)})
    assert low == {1: ["battery 50 %: the flight needs about 30 % of its 100 Wh (30.1 Wh) "
                       "and would end below its 20 % failsafe"]}
    # The leader: 16 %, below the 20 % failsafe before it leaves.
    assert check({1: ready(1, 0.0, battery_pct=16.0), 2: ready(2, 5.0)}) == {
        1: ["battery 16 % at or below its 20 % failsafe"]}
    assert check({1: ready(1, 0.0), 2: ready(2, 5.0)}, batteries={1: BATTERY, 2: None}) == {
        2: ["battery parameters (BATT_CAPACITY, BATT_LOW_MAH) not read"]}


def test_where_it_stands_its_fix_and_its_state() -> None:
    states = {1: ready(1, 0.0, armed=True, failsafe="Failsafe: battery"),
              2: ready(2, 5.0 + 30.0, gps_fix=2)}
    assert check(states) == {
        1: ["already armed", "in failsafe (Failsafe: battery)"],
        2: ["GPS fix type 2, needs a 3D fix (3)",
            "30 m from its home spot (5 m east, 0 m north of the mission's home; at most "
            "25 m)"]}
    aloft = ready(2, 5.0)
    aloft.track.append(TrackPoint(2.0, 5.0, 0.0, 12.0))
    silent = VehicleState(1, ORIGIN)
    assert check({1: silent, 2: aloft}) == {
        1: ["no GPS_RAW_INT heard", "no position heard", "no battery level heard"],
        2: ["not on the ground (12.0 m up)"]}


def row(status: str, reason: str | None = None) -> dict[str, object]:
    return {"status": status, "reason": reason}


REACHED = [{"id": "A", "reached_s": 10.0}, {"id": "B", "reached_s": 20.0}]


@pytest.mark.parametrize(("vehicles", "targets", "interrupted", "result", "code", "reasons"), [
    ({"1": row("completed"), "2": row("completed")}, REACHED, False, "success", 0, []),
    # The run: followers flew, the leader failed safe, no target reached.
    ({"1": row("failsafe", "Failsafe: battery"), "2": row("completed")},
     [{"id": "A", "reached_s": None}, {"id": "B", "reached_s": None}], False,
     "mission_failed", 1, ["vehicle 1: failsafe (Failsafe: battery)",
                           "2 of 2 targets not reached: A, B"]),
    # Every vehicle landed where it should, but a target was skipped: still a failure.
    ({"1": row("completed")}, [{"id": "A", "reached_s": 3.0}, {"id": "B", "reached_s": None}],
     False, "mission_failed", 1, ["1 of 2 targets not reached: B"]),
    ({"1": row("preflight", HELD), "2": row("preflight", "no autopilot heartbeat")},
     REACHED, False, "preflight_refused", 3, ["vehicle 2: preflight (no autopilot heartbeat)"]),
    ({"1": row("interrupted", "sent home at item 3, landed")}, REACHED, True,
     "interrupted", 130, ["vehicle 1: interrupted (sent home at item 3, landed)"]),
])
def test_the_outcome_and_its_exit_code(vehicles: dict[str, dict[str, object]],
                                       targets: list[dict[str, object]], interrupted: bool,
                                       result: str, code: int, reasons: list[str]) -> None:
    got = outcome(vehicles, targets, interrupted).to_dict()
    assert got == {"result": result, "exit_code": code, "reasons": reasons}
