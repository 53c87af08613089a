"""The vehicle model as pure functions: kinematics, energy (Eq. 17), missions, failsafes."""

from __future__ import annotations

import math

import pymap3d
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from policies.system_model import hover_power, propulsion_power
from vehicles_sim.clock import SimClock, time_boot_ms
from vehicles_sim.energy import Battery
from vehicles_sim.faults import Faults, FaultSpec
from vehicles_sim.geodesy import LocalFrame
from vehicles_sim.kinematics import Limits, move_toward
from vehicles_sim.mission import MissionItem, check_item
from vehicles_sim.modes import CopterMode
from vehicles_sim.params import Params
from vehicles_sim.telemetry import StreamSchedule
from vehicles_sim.vehicle import MissionState, VehicleModel

HOME = LocalFrame(47.397742, 8.545594, 488.0)
LIMITS = Limits(speed=10.0, climb=2.5, descent=1.5)


def point(east: float, north: float) -> tuple[int, int]:
    lat, lon, _ = HOME.to_geodetic(east, north, 0.0)
    return round(lat * 1e7), round(lon * 1e7)


def waypoint(seq: int, east: float, north: float, alt: float, hold: float = 0.0,
             command: int = mavlink.MAV_CMD_NAV_WAYPOINT) -> MissionItem:
    x, y = point(east, north)
    return MissionItem(seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command, param1=hold,
                       x=x, y=y, z=alt)


def home_item() -> MissionItem:
    x, y = point(0.0, 0.0)
    return MissionItem(0, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, x=x, y=y)


def takeoff_item(alt: float) -> MissionItem:
    return MissionItem(1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_TAKEOFF,
                       z=alt)


def rtl_item(seq: int) -> MissionItem:
    return MissionItem(seq, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)


def flying(params: dict[str, float] | None = None) -> VehicleModel:
    return VehicleModel(HOME, Params({"WPNAV_SPEED": 1000.0, "WPNAV_SPEED_UP": 250.0,
                                      "WPNAV_SPEED_DN": 150.0, "WPNAV_RADIUS": 200.0,
                                      **(params or {})}))


def run(model: VehicleModel, seconds: float, step: float = 0.5) -> None:
    for _ in range(round(seconds / step)):
        model.advance(step)


def test_move_toward_is_exact_on_a_3_4_5_leg():
    part = move_toward((0.0, 0.0, 0.0), (30.0, 40.0, 0.0), 2.0, LIMITS)
    assert part.position == pytest.approx((12.0, 16.0, 0.0))
    assert not part.arrived and part.horizontal_speed == pytest.approx(10.0)
    stop = move_toward((0.0, 0.0, 0.0), (30.0, 40.0, 0.0), 10.0, LIMITS, radius=5.0)
    assert stop.arrived and stop.elapsed == pytest.approx(4.5)
    assert stop.position == pytest.approx((27.0, 36.0, 0.0))


def test_climb_and_descent_rates_limit_vertical_legs():
    assert move_toward((0, 0, 0), (0, 0, 10), 100, LIMITS).elapsed == pytest.approx(4.0)
    assert move_toward((0, 0, 10), (0, 0, 0), 100, LIMITS).elapsed == pytest.approx(10 / 1.5)
    slow_climb = move_toward((0, 0, 0), (10, 0, 10), 100, LIMITS)
    assert slow_climb.elapsed == pytest.approx(4.0)
    assert slow_climb.horizontal_speed == pytest.approx(2.5)


def test_battery_integrates_power_and_reports_voltage():
    battery = Battery(capacity_wh=100.0)
    battery.drain(hover_power(), 3600.0)
    assert battery.used_j == pytest.approx(168.49 * 3600.0)
    assert battery.remaining_pct == 0.0
    assert battery.voltage == pytest.approx(14.0)
    assert Battery(capacity_wh=1.0).voltage == pytest.approx(16.8)


def test_mission_energy_is_eq6_integrated_over_the_flight():
    model = flying()
    model.replace_mission([home_item(), takeoff_item(10.0), waypoint(2, 100.0, 0.0, 10.0, 5.0)])
    assert model.arm() and model.start_mission()
    run(model, 4.0 + 9.8 + 5.0 + 0.2, step=0.1)
    # the waypoint sits on the 1e-7 degree grid, within 1 cm of 100 m east; after the hold
    # the vehicle hovers at the end of the mission for the last 0.2 s
    expected = hover_power() * (4.0 + 5.0 + 0.2) + propulsion_power(10.0) * 9.8
    assert model.energy_j == pytest.approx(expected, abs=propulsion_power(10.0) * 0.001)
    assert model.distance_m == pytest.approx(10.0 + 98.0, abs=0.01)
    reached = [e.value for e in model.events if e.kind == "reached"]
    assert reached == [1, 2]
    assert model.mission_state == MissionState.COMPLETE


def test_step_size_does_not_change_where_the_vehicle_is():
    paths = []
    for step in (0.05, 7.0):
        model = flying()
        model.replace_mission([home_item(), takeoff_item(20.0), waypoint(2, 300.0, 50.0, 30.0),
                               rtl_item(3)])
        model.arm()
        model.start_mission()
        run(model, 70.0, step)
        paths.append((model.position, model.energy_j, model.current_seq))
    assert paths[0][0] == pytest.approx(paths[1][0])
    assert paths[0][1] == pytest.approx(paths[1][1])
    assert paths[0][2] == paths[1][2]


def test_rtl_item_flies_home_lands_and_disarms():
    model = flying({"RTL_ALT": 1500.0})
    model.replace_mission([home_item(), takeoff_item(10.0), waypoint(2, 50.0, 0.0, 10.0),
                           rtl_item(3)])
    model.arm()
    model.start_mission()
    run(model, 60.0)
    assert model.landed and not model.armed
    assert model.position == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
    assert model.mission_state == MissionState.COMPLETE
    assert model.current_seq == 3


def test_guided_takeoff_needs_guided_mode_and_arming():
    model = flying()
    assert not model.takeoff(10.0)
    model.set_mode(CopterMode.GUIDED)
    assert not model.takeoff(10.0)
    model.arm()
    assert model.takeoff(10.0)
    run(model, 4.0)
    assert model.position[2] == pytest.approx(10.0)
    assert not model.disarm() and model.armed


def test_low_battery_triggers_rtl():
    model = flying({"BATT_CAPACITY": 6.5, "BATT_LOW_MAH": 3.25})  # 0.1 Wh, RTL at half
    model.set_mode(CopterMode.GUIDED)
    model.arm()
    model.takeoff(10.0)
    run(model, 1.0, step=0.1)
    assert model.mode == CopterMode.GUIDED
    run(model, 0.2, step=0.1)
    assert model.mode == CopterMode.RTL and model.failsafe == "battery"


def test_geofence_triggers_rtl_at_the_radius():
    model = flying({"FENCE_ENABLE": 1.0, "FENCE_RADIUS": 50.0})
    model.replace_mission([home_item(), takeoff_item(10.0), waypoint(2, 100.0, 0.0, 10.0)])
    model.arm()
    model.start_mission()
    run(model, 4.0 + 5.5, step=0.1)
    assert model.mode == CopterMode.RTL and model.failsafe == "fence"
    assert 50.0 <= model.home_distance_m < 51.1  # on the radius is out, as in ArduCopter


def test_auto_needs_a_mission():
    model = flying()
    assert not model.set_mode(CopterMode.AUTO)
    model.replace_mission([home_item(), takeoff_item(5.0)])
    assert model.set_mode(CopterMode.AUTO)


@pytest.mark.parametrize(
    ("item", "result"),
    [
        (waypoint(1, 10, 10, 10), mavlink.MAV_MISSION_ACCEPTED),
        (waypoint(1, 10, 10, 10, command=mavlink.MAV_CMD_NAV_LOITER_TO_ALT),
         mavlink.MAV_MISSION_UNSUPPORTED),
        (MissionItem(1, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, mavlink.MAV_CMD_NAV_WAYPOINT,
                     x=1, y=1), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
        (MissionItem(1, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_DO_SET_SERVO),
         mavlink.MAV_MISSION_ACCEPTED),
        (MissionItem(1, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_NAV_WAYPOINT, x=int(91e7)),
         mavlink.MAV_MISSION_INVALID_PARAM5_X),
        (waypoint(1, 10, 10, 10, hold=-1), mavlink.MAV_MISSION_INVALID_PARAM1),
    ],
)
def test_check_item(item, result):
    assert check_item(item) == result


def test_clock_follows_speedup_and_stamps_time_boot_ms():
    now = [100.0]
    clock = SimClock(50.0, wall=lambda: now[0])
    now[0] = 100.5
    assert clock.now() == pytest.approx(25.0)
    assert time_boot_ms(25.0) == 25000
    assert time_boot_ms(2**32 / 1000 + 1.0) == 1000
    with pytest.raises(ValueError):
        SimClock(201.0)
    with pytest.raises(ValueError):
        SimClock(0.5)


def test_local_frame_round_trips_and_stays_close_to_the_ellipsoid():
    lat, lon, alt = HOME.to_geodetic(1500.0, -800.0, 30.0)
    assert HOME.to_enu(lat, lon, alt) == pytest.approx((1500.0, -800.0, 30.0), abs=1e-6)
    exact = pymap3d.geodetic2enu(lat, lon, alt, HOME.lat0, HOME.lon0, HOME.alt0)
    assert math.dist(exact[:2], (1500.0, -800.0)) < 0.5


def test_faults_drop_about_the_set_fraction_reproducibly():
    spec = FaultSpec(drop_in=0.2, delay_s=0.01, jitter_s=0.02, seed=7)
    fates = [Faults(spec).inbound() for _ in range(1)]
    first, second = Faults(spec), Faults(spec)
    run_a = [first.inbound() for _ in range(5000)]
    run_b = [second.inbound() for _ in range(5000)]
    assert run_a == run_b and fates[0] == run_a[0]
    dropped = sum(fate is None for fate in run_a) / len(run_a)
    assert 0.18 < dropped < 0.22
    assert all(0.01 <= fate <= 0.03 for fate in run_a if fate is not None)
    with pytest.raises(ValueError):
        FaultSpec(drop_out=1.5)


def test_stream_schedule_keeps_the_set_rate():
    schedule = StreamSchedule({mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0})
    sent = sum(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT in schedule.due(t * 0.025)
               for t in range(400))
    assert sent == 100
    assert schedule.set_interval_us(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, -1)
    assert schedule.interval_us(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT) == -1
    assert not schedule.set_interval_us(mavlink.MAVLINK_MSG_ID_SCALED_IMU, 1000)


def test_params_refuse_out_of_range_values():
    params = Params()
    assert params.set("FENCE_RADIUS", 30.0) and params["FENCE_RADIUS"] == 30.0
    assert not params.set("FENCE_RADIUS", 29.0) and params["FENCE_RADIUS"] == 30.0
    assert not params.set("FENCE_RADIUS", math.nan) and params["FENCE_RADIUS"] == 30.0
    assert not params.set("NO_SUCH", 1.0)
