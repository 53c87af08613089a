"""The mission items and messages of issue 16, item 5: NAV_DELAY, NAV_LOITER_TIME,
NAV_LOITER_UNLIM, DO_SET_HOME, CONDITION_YAW (as items and commands) and PROTOCOL_VERSION.

Model tests check exact times and positions worked out by hand (10 m/s, climb 2.5 m/s,
descent 1.5 m/s, acceptance radius 0); real-client tests fly them with MAVSDK (its Mission
plugin, and MavlinkDirect for PROTOCOL_VERSION) and pymavlink (with a dialect that pymavlink's
generator builds for PROTOCOL_VERSION).
"""

from __future__ import annotations

import asyncio
import importlib.util
import json
import math
import time
from pathlib import Path

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
from mavsdk.asyncio.plugins.mission import MissionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.mavlink_direct import MavlinkMessage as DirectMessage
from mavsdk.plugins.mission import MissionItem as PlanItem
from mavsdk.plugins.mission import MissionPlan
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from pymavlink.generator import mavgen

from policies.system_model import hover_power
from tests.conftest import free_udp_port, free_udp_port_block
from tests.test_vehicle_mavlink import config, take_off
from vehicles_sim import telemetry
from vehicles_sim.clock import seconds_until
from vehicles_sim.geodesy import LocalFrame
from vehicles_sim.groundstation import GroundStation
from vehicles_sim.mission import MissionItem, check_item
from vehicles_sim.modes import CopterMode
from vehicles_sim.params import Params
from vehicles_sim.protocol_version import CRC_EXTRA, ProtocolVersionMessage
from vehicles_sim.swarm import Swarm, SwarmConfig
from vehicles_sim.vehicle import VehicleModel

HOME = LocalFrame(47.397742, 8.545594, 488.0)
REL = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
MISSION_FRAME = mavlink.MAV_FRAME_MISSION
MIDNIGHT = 1_700_006_400.0
"""A Unix time at 00:00:00 UTC (19676 days after the epoch)."""


def item(seq: int, command: int, *params: float, east: float = 0.0, north: float = 0.0,
         z: float = 0.0, frame: int = REL) -> MissionItem:
    p = [*params, *([0.0] * (4 - len(params)))]
    x = y = 0
    if east or north:
        lat, lon, _ = HOME.to_geodetic(east, north, 0.0)
        x, y = round(lat * 1e7), round(lon * 1e7)
    return MissionItem(seq, frame, command, 0, 1, *p, x=x, y=y, z=z)


def at(model: VehicleModel, it: MissionItem) -> tuple[float, float]:
    """(east, north) of `it` in the model's frame (degE7 rounding moves it by under 1 cm)."""
    east, north, _ = model.frame.to_enu(it.lat, it.lon, model.frame.alt0)
    return east, north


def hovering(alt: float = 10.0, utc_at_boot: float = MIDNIGHT) -> VehicleModel:
    """Taken off in GUIDED to `alt` (4 s for 10 m), hovering over home."""
    params = Params({"WPNAV_SPEED": 1000.0, "WPNAV_SPEED_UP": 250.0,
                     "WPNAV_SPEED_DN": 150.0, "WPNAV_RADIUS": 0.0})
    model = VehicleModel(HOME, params, utc_at_boot=utc_at_boot)
    assert model.set_mode(CopterMode.GUIDED) and model.arm() and model.takeoff(alt)
    model.advance(alt / 2.5)
    assert model.position == pytest.approx((0.0, 0.0, alt))
    return model


def fly(model: VehicleModel, items: list[MissionItem]) -> None:
    """Upload home + `items` and switch to AUTO (in the air: item 1 starts at once)."""
    home = MissionItem(0, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT,
                       x=round(HOME.lat0 * 1e7), y=round(HOME.lon0 * 1e7), z=HOME.alt0)
    model.replace_mission([home, *items])
    model.events.clear()
    assert model.set_mode(CopterMode.AUTO)


def texts(model: VehicleModel) -> list[str]:
    return [str(e.value) for e in model.events if e.kind == "text"]


def reached(model: VehicleModel) -> list[int]:
    return [int(e.value) for e in model.events if e.kind == "reached"]  # type: ignore[arg-type]


# --- check_item --------------------------------------------------------------------------

NAN, INF = math.nan, math.inf
P = mavlink


@pytest.mark.parametrize(("command", "params", "frame", "result"), [
    (P.MAV_CMD_NAV_DELAY, (5.0, -1, -1, -1), MISSION_FRAME, P.MAV_MISSION_ACCEPTED),
    (P.MAV_CMD_NAV_DELAY, (-1, 13, 30, 0), MISSION_FRAME, P.MAV_MISSION_ACCEPTED),
    (P.MAV_CMD_NAV_DELAY, (NAN, -1, -1, -1), MISSION_FRAME, P.MAV_MISSION_INVALID_PARAM1),
    (P.MAV_CMD_NAV_DELAY, (-2, -1, -1, -1), MISSION_FRAME, P.MAV_MISSION_INVALID_PARAM1),
    (P.MAV_CMD_NAV_DELAY, (70_000, -1, -1, -1), MISSION_FRAME, P.MAV_MISSION_INVALID_PARAM1),
    (P.MAV_CMD_NAV_DELAY, (-1, 24, 0, 0), MISSION_FRAME, P.MAV_MISSION_INVALID_PARAM2),
    (P.MAV_CMD_NAV_DELAY, (-1, -1, 7.5, 0), MISSION_FRAME, P.MAV_MISSION_INVALID_PARAM3),
    (P.MAV_CMD_NAV_DELAY, (-1, -1, -1, INF), MISSION_FRAME, P.MAV_MISSION_INVALID_PARAM4),
    (P.MAV_CMD_NAV_LOITER_TIME, (5, 0, 0, NAN), REL, P.MAV_MISSION_INVALID_PARAM4),
    (P.MAV_CMD_NAV_LOITER_TIME, (-1, 0, 0, 0), REL, P.MAV_MISSION_INVALID_PARAM1),
    (P.MAV_CMD_NAV_LOITER_UNLIM, (0, 0, 0, 0), REL, P.MAV_MISSION_ACCEPTED),
    (P.MAV_CMD_NAV_LOITER_UNLIM, (0, 0, INF, 0), REL, P.MAV_MISSION_INVALID_PARAM3),
    (P.MAV_CMD_NAV_LOITER_UNLIM, (0, 0, 0, 0), MISSION_FRAME,
     P.MAV_MISSION_UNSUPPORTED_FRAME),
    (P.MAV_CMD_DO_SET_HOME, (1, 0, 0, 0), MISSION_FRAME, P.MAV_MISSION_ACCEPTED),
    (P.MAV_CMD_DO_SET_HOME, (0, 0, 0, 0), MISSION_FRAME, P.MAV_MISSION_UNSUPPORTED_FRAME),
    (P.MAV_CMD_DO_SET_HOME, (0, 0, 0, 0), REL, P.MAV_MISSION_ACCEPTED),
    (P.MAV_CMD_DO_SET_HOME, (0.5, 0, 0, 0), REL, P.MAV_MISSION_INVALID_PARAM1),
    (P.MAV_CMD_DO_SET_HOME, (0, NAN, 0, 0), REL, P.MAV_MISSION_INVALID_PARAM2),
    (P.MAV_CMD_CONDITION_YAW, (90, 30, 1, 0), MISSION_FRAME, P.MAV_MISSION_ACCEPTED),
    (P.MAV_CMD_CONDITION_YAW, (361, 30, 1, 0), MISSION_FRAME, P.MAV_MISSION_INVALID_PARAM1),
    (P.MAV_CMD_CONDITION_YAW, (90, -1, 1, 0), MISSION_FRAME, P.MAV_MISSION_INVALID_PARAM2),
    (P.MAV_CMD_CONDITION_YAW, (90, NAN, 1, 0), MISSION_FRAME, P.MAV_MISSION_INVALID_PARAM2),
    (P.MAV_CMD_CONDITION_YAW, (90, 30, 2, 0), MISSION_FRAME, P.MAV_MISSION_INVALID_PARAM3),
    (P.MAV_CMD_CONDITION_YAW, (90, 30, 1, 0.5), MISSION_FRAME, P.MAV_MISSION_INVALID_PARAM4),
    (P.MAV_CMD_NAV_LOITER_TURNS, (1, 0, 0, 0), REL, P.MAV_MISSION_UNSUPPORTED),
    (P.MAV_CMD_NAV_SPLINE_WAYPOINT, (0, 0, 0, 0), REL, P.MAV_MISSION_UNSUPPORTED),
])
def test_check_item_takes_the_new_items_with_their_ranges(command, params, frame, result):
    assert check_item(item(1, command, *params, north=10.0, frame=frame)) == result


def test_a_set_home_item_off_the_globe_is_refused_on_its_coordinate():
    off = MissionItem(1, REL, mavlink.MAV_CMD_DO_SET_HOME, x=910_000_000, y=0)
    assert check_item(off) == mavlink.MAV_MISSION_INVALID_PARAM5_X
    assert check_item(MissionItem(1, REL, mavlink.MAV_CMD_DO_SET_HOME, x=1, y=1, z=NAN)) == \
        mavlink.MAV_MISSION_INVALID_PARAM7


# --- NAV_DELAY -----------------------------------------------------------------------------

def test_nav_delay_holds_where_the_vehicle_is_for_param1_seconds():
    model = hovering()
    nxt = item(2, mavlink.MAV_CMD_NAV_WAYPOINT, north=100.0, z=10.0)
    fly(model, [item(1, mavlink.MAV_CMD_NAV_DELAY, 5.0, -1, -1, -1, frame=MISSION_FRAME),
                nxt])
    energy = model.energy_j
    model.advance(4.9)
    assert model.position == (0.0, 0.0, 10.0) and model.velocity == (0.0, 0.0, 0.0)
    assert model.current_seq == 1
    assert model.energy_j == pytest.approx(energy + hover_power() * 4.9)
    model.advance(0.1 + 2.5)  # the delay ends at 5 s, then 2.5 s at 10 m/s north
    assert model.current_seq == 2
    assert model.position == pytest.approx((0.0, 25.0, 10.0), abs=1e-6)
    assert texts(model) == ["Delaying 5 sec"]
    assert reached(model) == []  # ArduCopter reports no NAV_DELAY as reached


def test_seconds_until_counts_to_the_next_utc_time_of_day_as_ardupilot():
    now = MIDNIGHT + 11 * 3600 + 59 * 60 + 50.25  # 11:59:50.25 UTC
    assert seconds_until(now, 12, 0, 0) == pytest.approx(9.75)
    assert seconds_until(now, 11, 59, 50) == pytest.approx(86_400 - 0.25)  # just past: tomorrow
    assert seconds_until(now, -1, 0, 30) == pytest.approx(40.0 - 0.25)  # 12:00:30
    assert seconds_until(now, -1, -1, 55) == pytest.approx(4.75)  # within the minute
    assert seconds_until(now, 12, -1, -1) == pytest.approx(9.75)  # -1 below a field: 0
    assert seconds_until(now, -1, -1, -1) == 0.0


def test_nav_delay_to_a_time_of_day_waits_on_the_ground_then_takes_off():
    params = Params({"WPNAV_SPEED_UP": 250.0})
    model = VehicleModel(HOME, params, utc_at_boot=MIDNIGHT + 12 * 3600 - 20.0)  # 11:59:40
    home = MissionItem(0, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT)
    model.replace_mission([home, item(1, mavlink.MAV_CMD_NAV_DELAY, -1, 12, 0, 0,
                                      frame=MISSION_FRAME),
                           item(2, mavlink.MAV_CMD_NAV_TAKEOFF, z=10.0)])
    assert model.set_mode(CopterMode.GUIDED) and model.arm()
    model.advance(5.0)
    assert model.start_mission()  # at 11:59:45 UTC: wait 15 s on the ground
    model.advance(14.9)
    assert model.landed and model.armed and model.position == (0.0, 0.0, 0.0)
    assert model.energy_j == 0.0
    model.advance(0.1 + 2.0)
    assert not model.landed and model.position == pytest.approx((0.0, 0.0, 5.0))
    assert "Delaying 15 sec" in texts(model)


# --- NAV_LOITER_TIME and NAV_LOITER_UNLIM ----------------------------------------------------

def test_loiter_time_flies_to_its_point_and_holds_param1_seconds_there():
    model = hovering()
    loiter = item(1, mavlink.MAV_CMD_NAV_LOITER_TIME, 4.0, north=30.0, z=15.0)
    fly(model, [loiter, item(2, mavlink.MAV_CMD_NAV_WAYPOINT, east=20.0, north=30.0, z=15.0)])
    spot = (*at(model, loiter), 15.0)
    model.advance(3.0)  # 30 m at 10 m/s (the 5 m climb takes 2 s of it)
    assert model.position == pytest.approx(spot, abs=1e-9)
    assert reached(model) == []
    model.advance(3.9)
    assert model.position == pytest.approx(spot, abs=1e-9) and model.current_seq == 1
    model.advance(0.1)
    assert reached(model) == [1] and model.current_seq == 2  # reached after the time
    model.advance(1.0)
    assert model.position[0] == pytest.approx(spot[0] + 10.0, abs=0.01)


def test_loiter_time_at_altitude_zero_keeps_the_current_altitude():
    model = hovering(12.0)
    fly(model, [item(1, mavlink.MAV_CMD_NAV_LOITER_TIME, 2.0, east=10.0, z=0.0)])
    model.advance(1.0)
    assert model.position[2] == 12.0 and model.position[0] == pytest.approx(10.0, abs=0.01)


def test_loiter_unlim_holds_until_the_current_item_changes():
    model = hovering()
    loiter = item(1, mavlink.MAV_CMD_NAV_LOITER_UNLIM, east=20.0, z=10.0)
    fly(model, [loiter, item(2, mavlink.MAV_CMD_NAV_WAYPOINT, east=20.0, north=20.0, z=10.0)])
    model.advance(2.0)
    spot = (*at(model, loiter), 10.0)
    energy = model.energy_j
    for _ in range(10):
        model.advance(100.0)
    assert model.position == pytest.approx(spot, abs=1e-9) and model.current_seq == 1
    assert model.energy_j == pytest.approx(energy + hover_power() * 1000.0)
    assert model.set_current(2)
    model.advance(1.0)
    assert model.position[1] == pytest.approx(10.0, abs=0.01)


def test_loiter_unlim_ends_with_a_mode_change():
    model = hovering()
    fly(model, [item(1, mavlink.MAV_CMD_NAV_LOITER_UNLIM, z=10.0)])
    model.advance(50.0)
    assert model.set_mode(CopterMode.LAND)
    model.advance(10.0 / 1.5)
    assert model.landed and not model.armed


# --- DO_SET_HOME ---------------------------------------------------------------------------

def test_set_home_at_a_location_keeps_the_vehicle_in_place_and_rtl_lands_there():
    model = hovering()
    lat, lon, _ = HOME.to_geodetic(30.0, 40.0, 0.0)
    before = model.frame.to_geodetic(*model.position)
    assert model.set_home((lat, lon, HOME.alt0))
    assert (model.frame.lat0, model.frame.lon0, model.frame.alt0) == (lat, lon, HOME.alt0)
    assert model.frame.to_geodetic(*model.position) == pytest.approx(before, abs=1e-12)
    assert model.position == pytest.approx((-30.0, -40.0, 10.0), abs=1e-3)
    assert [e.kind for e in model.events].count("home") == 1
    assert telemetry.home_position(model).latitude == round(lat * 1e7)
    assert model.set_mode(CopterMode.RTL)
    model.advance(2.0 + 5.0 + 15.0 / 1.5 + 0.01)  # climb to 15 m, 50 m home, descend 15 m
    assert model.landed and not model.armed
    assert model.position == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)


def test_set_home_here_in_the_air_puts_home_at_the_vehicle_and_the_ground_stays():
    model = hovering()
    assert model.reposition(*HOME.to_geodetic(0.0, 50.0, 0.0)[:2], 10.0)
    model.advance(5.0)
    assert model.set_home()
    assert model.position == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    assert model.frame.alt0 == pytest.approx(HOME.alt0 + 10.0)
    assert model.ground_up == pytest.approx(-10.0)
    assert model.set_mode(CopterMode.LAND)
    model.advance(10.0 / 1.5)
    assert model.landed and model.position[2] == pytest.approx(-10.0)


def test_set_home_far_from_the_origin_is_refused():
    model = hovering()
    lat, lon, _ = HOME.to_geodetic(0.0, 60_000.0, 0.0)
    assert not model.set_home((lat, lon, HOME.alt0))
    assert model.frame == HOME


def test_set_home_item_moves_home_before_the_mission_returns():
    model = hovering()
    new_home = item(1, mavlink.MAV_CMD_DO_SET_HOME, 0.0, east=-20.0, z=0.0)
    fly(model, [new_home, item(2, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, frame=MISSION_FRAME)])
    model.advance(2.0 + 2.0 + 15.0 / 1.5 + 0.01)  # up to 15 m, 20 m west, down 15 m
    assert model.landed
    assert model.frame.to_geodetic(*model.position)[:2] == pytest.approx(
        (new_home.lat, new_home.lon), abs=1e-9)


# --- CONDITION_YAW -------------------------------------------------------------------------

def test_condition_yaw_turns_at_the_given_rate_and_stops_on_the_angle():
    model = hovering()
    assert model.condition_yaw(90.0, 30.0, 1, False)
    model.advance(1.0)
    assert model.heading_deg == pytest.approx(30.0)
    model.advance(2.5)
    assert model.heading_deg == 90.0
    assert model.position == (0.0, 0.0, 10.0)


@pytest.mark.parametrize(("start", "angle", "rate", "direction", "relative", "after_1s", "end",
                          "seconds"), [
    (0.0, 90.0, 30.0, -1, False, 330.0, 90.0, 9.0),    # counter-clockwise the long way
    (0.0, 270.0, 45.0, 0, False, 315.0, 270.0, 2.0),   # the short way is counter-clockwise
    (100.0, 45.0, 15.0, -1, True, 85.0, 55.0, 3.0),    # relative, counter-clockwise
    (350.0, 20.0, 10.0, 0, True, 0.0, 10.0, 2.0),      # relative, clockwise through north
    (0.0, 180.0, 0.0, 0, False, 60.0, 180.0, 3.0),     # rate 0: ATC_SLEW_YAW's 60 deg/s
    (0.0, 180.0, 500.0, 0, False, 60.0, 180.0, 3.0),   # and no faster
])
def test_condition_yaw_directions_and_rates(start, angle, rate, direction, relative, after_1s,
                                            end, seconds):
    model = hovering()
    model.heading_deg = start
    assert model.condition_yaw(angle, rate, direction, relative)
    model.advance(1.0)
    assert model.heading_deg == pytest.approx(after_1s)
    model.advance(seconds - 1.0)
    assert model.heading_deg == pytest.approx(end)


def test_condition_yaw_item_turns_during_a_following_delay_and_telemetry_reports_it():
    model = hovering()
    fly(model, [item(1, mavlink.MAV_CMD_CONDITION_YAW, 270.0, 45.0, 1, 0, frame=MISSION_FRAME),
                item(2, mavlink.MAV_CMD_NAV_DELAY, 10.0, -1, -1, -1, frame=MISSION_FRAME)])
    model.advance(2.0)
    assert model.heading_deg == pytest.approx(90.0) and model.current_seq == 2
    model.advance(4.0)
    assert model.heading_deg == 270.0
    assert telemetry.global_position_int(model).hdg == 27000
    assert telemetry.vfr_hud(model).heading == 270
    assert telemetry.attitude(model).yaw == pytest.approx(-math.pi / 2)


def test_flying_horizontally_faces_the_course_and_ends_a_turn():
    model = hovering()
    assert model.condition_yaw(180.0, 10.0, 0, False)
    model.advance(1.0)
    assert model.reposition(*HOME.to_geodetic(100.0, 0.0, 0.0)[:2], 10.0)
    model.advance(1.0)
    assert model.heading_deg == pytest.approx(90.0)
    model.advance(20.0)
    assert model.heading_deg == pytest.approx(90.0)  # arrived: keeps the last course


def test_condition_yaw_command_needs_the_air_and_an_auto_yaw_mode():
    model = VehicleModel(HOME)
    assert not model.condition_yaw(90.0, 30.0, 1, False)  # on the ground
    model = hovering()
    assert model.set_mode(CopterMode.LOITER)
    assert not model.condition_yaw(90.0, 30.0, 1, False)
    assert model.set_mode(CopterMode.GUIDED)
    assert model.condition_yaw(90.0, 30.0, 1, False)
    model.advance(1.0)
    assert model.set_mode(CopterMode.LOITER)  # a mode change ends the turn
    model.advance(5.0)
    assert model.heading_deg == pytest.approx(30.0)


# --- real clients --------------------------------------------------------------------------

async def _mavsdk_system(port: int) -> tuple[Mavsdk, object]:
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    system = await mavsdk.first_autopilot(timeout_s=10)
    assert system is not None
    while getattr(await system.autopilot_type(), "name", "") != "ARDUPILOT":
        await asyncio.sleep(0.05)
    return mavsdk, system


def _plan_item(home: LocalFrame, east: float, north: float, alt: float,
               **fields: object) -> PlanItem:
    lat, lon, _ = home.to_geodetic(east, north, 0.0)
    return PlanItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=alt, **fields)


PLAN_FIELDS = ("latitude_deg", "longitude_deg", "relative_altitude_m", "speed_m_s",
               "is_fly_through", "gimbal_pitch_deg", "gimbal_yaw_deg", "camera_action",
               "loiter_time_s", "camera_photo_interval_s", "acceptance_radius_m", "yaw_deg",
               "camera_photo_distance_m", "vehicle_action")


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == pytest.approx(b, abs=1e-6) or (math.isnan(a) and math.isnan(b))
    return a == b


def _swarm(speedup: float) -> tuple[Swarm, int]:
    port = free_udp_port_block(1)
    return Swarm(SwarmConfig(vehicles=1, speedup=speedup, listen_base_port=0,
                             offboard_base_port=port, gcs_port=free_udp_port())), port


async def test_mavsdk_mission_plugin_uploads_and_downloads_a_plan_unchanged():
    """MAVSDK's Mission plugin (not MissionRaw) round-trips a plan with a loiter time (a
    NAV_DELAY after the waypoint), speeds (DO_CHANGE_SPEED), acceptance radii, a yaw and a
    fly-through. Its first item lands in ArduPilot's home slot, seq 0, which the vehicle
    stores as uploaded (see docs/vehicles.md on why MAVSDK cannot read an ArduPilot home).
    No takeoff or land actions: MAVSDK sends them with NaN params 1-3, which ArduCopter's
    parameter check refuses (this vehicle does not check those yet)."""
    swarm, port = _swarm(20.0)
    with swarm:
        home = swarm.vehicles[0].model.frame
        plan = MissionPlan([
            _plan_item(home, 0.0, 0.0, 10.0, is_fly_through=True, acceptance_radius_m=2.0),
            _plan_item(home, 0.0, 40.0, 12.0, speed_m_s=6.0, loiter_time_s=3.0,
                       acceptance_radius_m=1.5, yaw_deg=90.0),
            _plan_item(home, 20.0, 40.0, 12.0, is_fly_through=True, acceptance_radius_m=3.0),
            _plan_item(home, 20.0, 0.0, 10.0, loiter_time_s=1.0, acceptance_radius_m=1.0),
        ])
        mavsdk, system = await _mavsdk_system(port)
        try:
            mission = MissionAsync(system)
            await asyncio.wait_for(mission.upload_mission(plan), 10)
            stored = swarm.vehicles[0].model.mission
            assert [it.command for it in stored] == [16, 16, 178, 93, 16, 16, 93]
            back = await asyncio.wait_for(mission.download_mission(), 10)
        finally:
            mavsdk.destroy()
    assert len(back.mission_items) == len(plan.mission_items)
    for sent, got in zip(plan.mission_items, back.mission_items, strict=True):
        for name in PLAN_FIELDS:
            assert _same(getattr(sent, name), getattr(got, name)), (name, str(sent), str(got))


async def test_mavsdk_mission_flight_holds_loiter_time_s_at_the_waypoint():
    """MAVSDK flies a loiter time as its waypoint (hold 0.5 s, MAVSDK's own for a waypoint
    that is not flown through) and a NAV_DELAY of loiter_time_s: the vehicle stands at the
    waypoint for 3.5 s of vehicle time, read from GPS_RAW_INT's stamps."""
    swarm, port = _swarm(4.0)
    with swarm:
        home = swarm.vehicles[0].model.frame
        plan = MissionPlan([
            _plan_item(home, 0.0, 0.0, 10.0, is_fly_through=True),  # the home slot
            _plan_item(home, 0.0, 30.0, 10.0, loiter_time_s=3.0),
            _plan_item(home, 20.0, 30.0, 10.0, is_fly_through=True),
        ])
        wp_lat, wp_lon, _ = home.to_geodetic(0.0, 30.0, 0.0)
        mavsdk, system = await _mavsdk_system(port)
        try:
            mission, action = MissionAsync(system), ActionAsync(system)
            telem = TelemetryAsync(system)
            await mission.upload_mission(plan)
            await telem.set_rate_raw_gps(40.0)
            fixes = []

            async def record() -> None:
                async for gps in telem.subscribe_raw_gps():
                    fixes.append(gps)

            recorder = asyncio.create_task(record())
            while not fixes:  # MAVSDK's first fix comes some 1 s after subscribing
                await asyncio.sleep(0.02)
            await action.arm()
            await action.set_takeoff_altitude(10.0)
            await action.takeoff()
            await mission.start_mission()
            async for progress in mission.subscribe_mission_progress():
                if progress.current == progress.total == 3:
                    break
            recorder.cancel()
        finally:
            mavsdk.destroy()
    wp = home.to_enu(wp_lat, wp_lon, 0.0)[:2]
    still = [i for i, gps in enumerate(fixes) if gps.velocity_m_s == 0.0 and math.dist(
        home.to_enu(gps.latitude_deg, gps.longitude_deg, 0.0)[:2], wp) < 1.1]
    assert still == list(range(still[0], still[-1] + 1))  # one stop there
    stamps = [gps.timestamp_us / 1e6 for gps in fixes]
    inside = stamps[still[-1]] - stamps[still[0]]  # the stop began and ended between
    around = stamps[still[-1] + 1] - stamps[still[0] - 1]  # fixes of the moving vehicle
    assert inside <= 3.5 + 1e-3 <= around + 2e-3 and around - inside < 1.0


def _generated_dialect(tmp_path: Path):
    """PROTOCOL_VERSION's definition (MAVLink's common.xml until 2025), generated into a
    Python dialect by pymavlink's own mavgen: an independent field order and CRC extra."""
    xml = tmp_path / "protocol_version.xml"
    xml.write_text("""<?xml version="1.0"?>
<mavlink><version>3</version><dialect>0</dialect><messages>
<message id="300" name="PROTOCOL_VERSION">
  <description>Version and capability of protocol version.</description>
  <field type="uint16_t" name="version">Currently active MAVLink version number * 100</field>
  <field type="uint16_t" name="min_version">Minimum MAVLink version supported</field>
  <field type="uint16_t" name="max_version">Maximum MAVLink version supported</field>
  <field type="uint8_t[8]" name="spec_version_hash">First 8 bytes of the git hash.</field>
  <field type="uint8_t[8]" name="library_version_hash">First 8 bytes of the git hash.</field>
</message></messages></mavlink>
""")
    out = tmp_path / "pv_dialect.py"
    opts = mavgen.Opts(str(out), wire_protocol="2.0", language="Python3", validate=False)
    assert mavgen.mavgen(opts, [str(xml)])
    spec = importlib.util.spec_from_file_location("pv_dialect", out)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_protocol_version_is_answered_and_decodes_with_a_dialect_that_has_it(tmp_path):
    dialect = _generated_dialect(tmp_path)
    generated = dialect.MAVLink_protocol_version_message
    assert generated.crc_extra == CRC_EXTRA
    assert generated.ordered_fieldnames == ProtocolVersionMessage.ordered_fieldnames
    with Swarm(config()) as swarm, GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        parser = dialect.MAVLink(None)
        parser.robust_parsing = True
        for command, params in ((mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION, (1,)),
                                (mavlink.MAV_CMD_REQUEST_MESSAGE, (300,))):
            gcs.send(mavlink.MAVLink_command_long_message(1, 1, command, 0, *params,
                                                          *([0.0] * (7 - len(params)))))
            answer = None
            deadline = time.monotonic() + 3.0
            while answer is None and time.monotonic() < deadline:
                gcs.sock.settimeout(max(deadline - time.monotonic(), 0.01))
                data, _ = gcs.sock.recvfrom(4096)
                found = [m for m in parser.parse_buffer(data) or []
                         if m.get_type() == "PROTOCOL_VERSION"]
                answer = found[0] if found else None
            assert answer is not None, command
            assert (answer.version, answer.min_version, answer.max_version) == (200, 100, 200)
            assert bytes(answer.spec_version_hash) == bytes(8)
            assert bytes(answer.library_version_hash) == bytes(8)


def test_set_home_by_command_then_rtl_lands_at_the_new_home():
    with Swarm(config(speedup=20.0)) as swarm, GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        frame = swarm.vehicles[0].model.frame
        take_off(gcs)
        assert gcs.recv(["GLOBAL_POSITION_INT"], 3.0, lambda m: m.relative_alt > 9_990)
        lat, lon, _ = frame.to_geodetic(-30.0, 40.0, 0.0)
        x, y = round(lat * 1e7), round(lon * 1e7)
        gcs.send(mavlink.MAVLink_command_int_message(
            1, 1, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 0, 0,
            x, y, frame.alt0))
        ack = gcs.recv(["COMMAND_ACK"], 2.0, lambda m: m.command == mavlink.MAV_CMD_DO_SET_HOME)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
        home = gcs.recv(["HOME_POSITION"], 2.0)
        assert home is not None and (home.latitude, home.longitude) == (x, y)
        here = gcs.recv(["GLOBAL_POSITION_INT"], 2.0)
        assert math.dist(frame.to_enu(here.lat / 1e7, here.lon / 1e7, 0.0)[:2], (0, 0)) < 0.01
        assert gcs.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH) == mavlink.MAV_RESULT_ACCEPTED
        landed = gcs.recv(["STATUSTEXT"], 5.0, lambda m: m.text.startswith("Landed"))
        assert landed is not None
        last = gcs.recv(["GLOBAL_POSITION_INT"], 2.0)
        assert (last.lat, last.lon) == (x, y) and abs(last.relative_alt) < 10


def test_condition_yaw_command_turns_at_the_given_rate_in_attitude():
    with Swarm(config(speedup=10.0)) as swarm, GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        assert gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                           mavlink.MAVLINK_MSG_ID_ATTITUDE, 25_000) == mavlink.MAV_RESULT_ACCEPTED
        take_off(gcs)
        assert gcs.recv(["GLOBAL_POSITION_INT"], 3.0, lambda m: m.relative_alt > 9_990)
        assert gcs.command(mavlink.MAV_CMD_CONDITION_YAW, 90, 20, 1, 0) == \
            mavlink.MAV_RESULT_ACCEPTED
        samples: list[tuple[float, float]] = []
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline and (not samples or samples[-1][1] < 90.0 - 1e-3):
            msg = gcs.recv(["ATTITUDE"], 1.0)
            if msg is not None:
                samples.append((msg.time_boot_ms / 1000.0, math.degrees(msg.yaw) % 360.0))
        turning = [(t, yaw) for t, yaw in samples if 5.0 < yaw < 85.0]
        assert len(turning) >= 5
        (t0, y0), (t1, y1) = turning[0], turning[-1]
        assert (y1 - y0) / (t1 - t0) == pytest.approx(20.0, rel=0.01)
        assert samples[-1][1] == pytest.approx(90.0, abs=1e-3)
        assert gcs.recv(["VFR_HUD"], 2.0).heading == 90
        assert gcs.recv(["GLOBAL_POSITION_INT"], 2.0).hdg == 9000
        assert gcs.command(mavlink.MAV_CMD_CONDITION_YAW, math.nan, 20, 1, 0) == \
            mavlink.MAV_RESULT_DENIED


async def test_mavsdk_decodes_protocol_version_from_request_message():
    swarm, port = _swarm(5.0)
    with swarm:
        mavsdk, system = await _mavsdk_system(port)
        try:
            direct = MavlinkDirectAsync(system)
            answers = direct.subscribe_message("PROTOCOL_VERSION")
            first = asyncio.ensure_future(answers.__anext__())
            await asyncio.sleep(0.2)  # the subscription is in place
            fields = {"target_system": 1, "target_component": 1, "confirmation": 0,
                      "command": mavlink.MAV_CMD_REQUEST_MESSAGE, "param1": 300,
                      **{f"param{i}": 0 for i in range(2, 8)}}
            ack = await direct.send_command(DirectMessage(
                message_name="COMMAND_LONG", target_system_id=1, target_component_id=1,
                fields_json=json.dumps(fields)))
            assert json.loads(ack.fields_json)["result"] == mavlink.MAV_RESULT_ACCEPTED
            answer = json.loads((await asyncio.wait_for(first, 5)).fields_json)
            await answers.aclose()
        finally:
            mavsdk.destroy()
    assert (answer["version"], answer["min_version"], answer["max_version"]) == (200, 100, 200)
    assert answer["spec_version_hash"] == answer["library_version_hash"] == [0] * 8
