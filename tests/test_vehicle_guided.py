"""What the vehicles advertise, they do (issue 16, item 2), seen from a pymavlink client:
GUIDED position and velocity setpoints read with ArduCopter's type-mask rules, the fence
flags of SYS_STATUS, and a battery charge state that follows the failsafe level."""

from __future__ import annotations

import math
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.test_vehicle_mavlink import config, take_off
from tests.test_vehicle_prearm import set_param
from vehicles_sim.geodesy import LocalFrame
from vehicles_sim.groundstation import GroundStation
from vehicles_sim.modes import CopterMode
from vehicles_sim.setpoints import Setpoint, from_global_int, from_local_ned
from vehicles_sim.swarm import Swarm

# Type masks as MAVLink defines them: bits 0-2 position, 3-5 velocity, 6-8 acceleration,
# 10 yaw, 11 yaw rate ignored.
POSITION_ONLY = 0b110111111000
VELOCITY_ONLY = 0b110111000111
ACCEL_ONLY = 0b110000111111
FRAME = LocalFrame(47.397742, 8.545594, 488.0)


def global_target(mask: int, lat: float, lon: float, alt: float,
                  frame: int = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                  v: tuple[float, float, float] = (0.0, 0.0, 0.0)
                  ) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_set_position_target_global_int_message(
        0, 1, 1, frame, mask, round(lat * 1e7), round(lon * 1e7), alt, *v, 0, 0, 0, 0, 0)


def local_target(mask: int, north: float, east: float, down: float,
                 v: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 frame: int = mavlink.MAV_FRAME_LOCAL_NED) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, frame, mask, north, east, down, *v, 0, 0, 0, 0, 0)


def test_the_type_mask_is_read_in_groups_as_ardupilot_reads_it() -> None:
    lat, lon = FRAME.to_geodetic(30.0, 40.0, 0.0)[:2]
    # Lat/lon travel as 1e-7 degrees, about a centimetre.
    assert _close(from_global_int(global_target(POSITION_ONLY, lat, lon, 20.0), FRAME),
                  (30.0, 40.0, 20.0))
    amsl = from_global_int(global_target(POSITION_ONLY, lat, lon, 508.0,
                                         mavlink.MAV_FRAME_GLOBAL_INT), FRAME)
    assert _close(amsl, (30.0, 40.0, 20.0))
    # NED velocity (north 2, east 1, down -0.5) is ENU (1, 2, 0.5).
    assert from_local_ned(local_target(VELOCITY_ONLY, 0, 0, 0, (2.0, 1.0, -0.5)),
                          (0, 0, 0)) == Setpoint(velocity=(1.0, 2.0, 0.5))
    # One position bit left clear: the position group counts (ArduCopter's POS_IGNORE test).
    assert from_local_ned(local_target(POSITION_ONLY | 0b011, 5.0, 6.0, -7.0), (0, 0, 0)) \
        == Setpoint(position=(6.0, 5.0, 7.0))
    assert from_local_ned(local_target(ACCEL_ONLY, 0, 0, 0), (0, 0, 0)) is None
    offset = local_target(POSITION_ONLY, 5.0, 6.0, -1.0, frame=mavlink.MAV_FRAME_LOCAL_OFFSET_NED)
    assert from_local_ned(offset, (100.0, 200.0, 10.0)) == Setpoint(position=(106.0, 205.0,
                                                                              11.0))
    body = local_target(POSITION_ONLY, 1, 1, 1, frame=mavlink.MAV_FRAME_BODY_FRD)
    assert from_local_ned(body, (0, 0, 0)) is None


def _close(setpoint: Setpoint | None, want: tuple[float, float, float]) -> bool:
    return (setpoint is not None and setpoint.position is not None
            and math.dist(setpoint.position, want) < 0.05)


def where(gcs: GroundStation, frame: LocalFrame) -> tuple[float, float, float, float]:
    """(east, north, up, north speed m/s) from the client's next GLOBAL_POSITION_INT."""
    msg = gcs.recv(["GLOBAL_POSITION_INT"], 2.0)
    assert msg is not None
    east, north, _ = frame.to_enu(msg.lat / 1e7, msg.lon / 1e7, frame.alt0)
    return east, north, msg.relative_alt / 1000.0, msg.vx / 100.0


def fly_until(gcs: GroundStation, frame: LocalFrame, goal: tuple[float, float, float],
              seconds: float) -> float:
    deadline, off = time.monotonic() + seconds, math.inf
    while time.monotonic() < deadline and off > 1.0:
        east, north, up, _ = where(gcs, frame)
        off = math.dist((east, north, up), goal)
    return off


def test_position_setpoints_fly_the_vehicle_there_in_guided() -> None:
    with Swarm(config(speedup=50.0)) as swarm, GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        frame = swarm.vehicles[0].model.frame
        caps = gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE,
                           mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        assert caps == mavlink.MAV_RESULT_ACCEPTED
        version = gcs.recv(["AUTOPILOT_VERSION"], 2.0)
        assert version is not None
        for bit in (mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT,
                    mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED):
            assert version.capabilities & bit
        take_off(gcs)
        assert fly_until(gcs, frame, (0.0, 0.0, 10.0), 5.0) < 1.0
        lat, lon = frame.to_geodetic(-40.0, 120.0, 0.0)[:2]
        gcs.send(global_target(POSITION_ONLY, lat, lon, 25.0))
        assert fly_until(gcs, frame, (-40.0, 120.0, 25.0), 8.0) < 1.0
        gcs.send(local_target(POSITION_ONLY, 10.0, 30.0, -12.0))  # NED from home
        assert fly_until(gcs, frame, (30.0, 10.0, 12.0), 8.0) < 1.0


def test_a_velocity_setpoint_lasts_guid_timeout_and_is_ignored_outside_guided() -> None:
    with Swarm(config(speedup=4.0)) as swarm, GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        frame = swarm.vehicles[0].model.frame
        take_off(gcs)
        assert fly_until(gcs, frame, (0.0, 0.0, 10.0), 8.0) < 1.0
        gcs.send(local_target(VELOCITY_ONLY, 0, 0, 0, (4.0, 0.0, 0.0)))
        speeds = [where(gcs, frame)[3] for _ in range(3)]
        assert max(speeds) == 4.0
        # 3 s of vehicle time at speed-up 4 is 0.75 s: then it holds, 12 m north.
        time.sleep(1.0)
        east, north, _, vn = where(gcs, frame)
        assert vn == 0.0 and math.isclose(north, 12.0, abs_tol=0.2) and abs(east) < 0.1
        assert gcs.command(mavlink.MAV_CMD_DO_SET_MODE, 1, CopterMode.LOITER) == \
            mavlink.MAV_RESULT_ACCEPTED
        gcs.send(local_target(POSITION_ONLY, 200.0, 0.0, -10.0))
        time.sleep(0.5)
        assert math.isclose(where(gcs, frame)[1], 12.0, abs_tol=0.2)


def test_the_fence_flag_shows_only_when_a_fence_is_on() -> None:
    """As on ArduCopter: present while FENCE_TYPE has a fence (7 by default), enabled only
    with FENCE_ENABLE."""
    with Swarm(config()) as swarm, GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        fence = mavlink.MAV_SYS_STATUS_GEOFENCE
        status = gcs.recv(["SYS_STATUS"], 3.0)
        assert status is not None
        assert status.onboard_control_sensors_present & fence
        assert not status.onboard_control_sensors_enabled & fence
        set_param(gcs, "FENCE_ENABLE", 1.0)
        status = gcs.recv(["SYS_STATUS"], 3.0,
                          lambda m: bool(m.onboard_control_sensors_enabled & fence))
        assert status is not None
        assert status.onboard_control_sensors_health & fence  # at home: not breached


def test_the_charge_state_follows_the_failsafe_level() -> None:
    params = {"BATT_CAPACITY": 1300.0, "BATT_LOW_MAH": 1170.0}  # 20 Wh, LOW at 90 %: ~30 s
    with Swarm(config(params=params, speedup=20.0)) as swarm, \
            GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        first = gcs.recv(["BATTERY_STATUS"], 3.0)
        assert first is not None
        assert first.charge_state == mavlink.MAV_BATTERY_CHARGE_STATE_OK
        assert first.time_remaining == 0  # on the ground, disarmed: not known
        take_off(gcs)
        flying = gcs.recv(["BATTERY_STATUS"], 3.0, lambda m: m.time_remaining > 0)
        assert flying is not None
        low = gcs.recv(["BATTERY_STATUS"], 10.0,
                       lambda m: m.charge_state != mavlink.MAV_BATTERY_CHARGE_STATE_OK)
        assert low is not None
        assert low.charge_state == mavlink.MAV_BATTERY_CHARGE_STATE_LOW
        assert low.battery_remaining <= 90
