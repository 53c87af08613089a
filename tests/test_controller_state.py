"""What the ground knows of a vehicle, from MAVLink messages alone (no sockets)."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from swarmctl.flight.state import VehicleState
from swarmctl.mission.geo import enu_to_geodetic

ORIGIN = (47.397742, 8.545594, 0.0)
FLOWN = (1, 3, 4, 5)
"""takeoff, two waypoints, RTL (seq 2 is DO_CHANGE_SPEED: never reported reached)."""


def _msg(m: mavlink.MAVLink_message, sysid: int = 1) -> mavlink.MAVLink_message:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    return mav.decode(bytearray(m.pack(mav)))


def _pos(t_s: float, east: float, north: float, up: float) -> mavlink.MAVLink_message:
    lat, lon, _ = enu_to_geodetic(east, north, 0.0, *ORIGIN)
    return _msg(mavlink.MAVLink_global_position_int_message(
        round(t_s * 1000), round(lat * 1e7), round(lon * 1e7), 0, round(up * 1000), 0, 0, 0, 0))


def _state() -> VehicleState:
    state = VehicleState(1, ORIGIN, FLOWN, {3: (300.0, 0.0), 4: (300.0, 400.0)})
    state.started = True
    return state


def test_sim_time_is_extrapolated_at_the_observed_speedup() -> None:
    state = _state()
    state.feed(_pos(10.0, 0, 0, 0), wall=100.0)
    state.feed(_pos(60.0, 0, 0, 0), wall=100.5)
    assert state.sim_now(100.7) == pytest.approx(60.0 + 0.2 * 100.0)


def test_reached_items_are_dated_and_lost_ones_recovered_from_mission_current() -> None:
    state = _state()
    state.feed(_pos(0.0, 0, 0, 0), wall=0.0)
    state.feed(_pos(10.0, 0, 0, 0), wall=1.0)
    got = state.feed(_msg(mavlink.MAVLink_mission_item_reached_message(1)), wall=2.0)
    assert [(r.seq, r.sim_s, r.inferred) for r in got] == [(1, 20.0, False)]
    assert state.feed(_msg(mavlink.MAVLink_mission_item_reached_message(2)), wall=2.0) == []
    got = state.feed(_msg(mavlink.MAVLink_mission_current_message(5, 4, 3, 0)), wall=3.0)
    assert [(r.seq, r.inferred) for r in got] == [(3, True), (4, True)]
    got = state.feed(_msg(mavlink.MAVLink_mission_current_message(5, 4, 5, 0)), wall=3.5)
    assert [(r.seq, r.inferred) for r in got] == [(5, True)]
    assert state.items_reached == len(FLOWN)


def test_ground_track_takes_each_waypoint_corner_and_dates_takeoff_and_landing() -> None:
    state = _state()
    for t, e, n, u, wall in [(0, 0, 0, 0, 0.0), (5, 0, 0, 0, 0.05), (10, 0, 0, 12, 0.1),
                             (20, 100, 0, 20, 0.2)]:
        state.feed(_pos(t, e, n, u), wall)
    state.feed(_msg(mavlink.MAVLink_mission_item_reached_message(3)), wall=0.3)
    state.feed(_pos(40, 300, 200, 20), wall=0.4)
    state.feed(_pos(60, 300, 400, 0.1), wall=0.6)
    assert state.took_off_s == 5.0
    assert state.landed_s == 60.0
    assert state.ground_distance_m == pytest.approx(300.0 + 400.0, abs=0.05)


def test_a_corner_recovered_late_from_mission_current_adds_no_detour() -> None:
    """MISSION_ITEM_REACHED of seqs 1 and 3 are lost; MISSION_CURRENT (working on seq 4)
    shows them two samples past the corner."""
    state = _state()
    for t, e, n, u, wall in [(0, 0, 0, 0, 0.0), (10, 0, 0, 12, 0.1), (20, 100, 0, 20, 0.2),
                             (40, 300, 200, 20, 0.4), (50, 300, 300, 20, 0.5)]:
        state.feed(_pos(t, e, n, u), wall)
    got = state.feed(_msg(mavlink.MAVLink_mission_current_message(4, 5, 3, 0)), wall=0.55)
    assert [(r.seq, r.inferred) for r in got] == [(1, True), (3, True)]
    state.feed(_pos(60, 300, 400, 20), wall=0.6)
    assert state.ground_distance_m == pytest.approx(300.0 + 400.0, abs=0.05)
    drawn = [c for p in state.track[-2:] for c in (p.east_m, p.north_m)]
    assert drawn == pytest.approx([300.0, 300.0, 300.0, 400.0], abs=0.01)  # no corner between


def test_failsafe_text_and_uncommanded_rtl_are_failsafes() -> None:
    state = _state()
    state.feed(_msg(mavlink.MAVLink_statustext_message(
        4, b"Failsafe: battery, returning to launch", 0, 0)), wall=1.0)
    assert state.failsafe == "Failsafe: battery, returning to launch"
    other = _state()
    armed_rtl = mavlink.MAVLink_heartbeat_message(2, 3, mavlink.MAV_MODE_FLAG_SAFETY_ARMED | 1,
                                                  6, 4, 3)
    other.feed(_msg(armed_rtl), wall=1.0)
    assert other.mode == "RTL" and other.failsafe is not None
    commanded = _state()
    commanded.rtl_commanded = True
    commanded.feed(_msg(armed_rtl), wall=1.0)
    assert commanded.failsafe is None


def _sys_status(remaining: int) -> mavlink.MAVLink_message:
    return _msg(mavlink.MAVLink_sys_status_message(0, 0, 0, 500, 15000, 100, remaining,
                                                   0, 0, 0, 0, 0, 0))


def test_battery_history_is_dated_on_the_simulated_clock() -> None:
    state = _state()
    state.feed(_sys_status(100), wall=0.0)  # before any stamp: no clock to date it by
    state.feed(_pos(10.0, 0, 0, 0), wall=100.0)
    state.feed(_pos(60.0, 0, 0, 0), wall=100.5)
    state.feed(_sys_status(97), wall=100.7)
    state.feed(_sys_status(-1), wall=100.8)  # "unknown" is no sample
    assert state.battery_track == [(pytest.approx(80.0), 97.0)]
    assert state.battery_pct == 97.0
