"""Telemetry messages built from the vehicle model, and the schedule of their rates.

Rates are in wall-clock Hz (the client reads them in real time); the stamps inside the
messages are simulated time, so at speed-up 100 consecutive 10 Hz positions are 10 s apart.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicles_sim.clock import time_boot_ms
from vehicles_sim.energy import flight_power
from vehicles_sim.modes import CopterMode
from vehicles_sim.params import FENCE_ALT_MAX_BIT, FENCE_CIRCLE_BIT, FENCE_POLYGON_BIT, MAH_TO_WH
from vehicles_sim.vehicle import VehicleModel
from vehicles_sim.yaw import course_deg

SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink.MAV_SYS_STATUS_AHRS
    | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY | mavlink.MAV_SYS_STATUS_PREARM_CHECK
)
"""Present, enabled and healthy."""
FENCE = mavlink.MAV_SYS_STATUS_GEOFENCE
"""As ArduCopter reports it: present while FENCE_TYPE has a fence to enforce, enabled while
FENCE_ENABLE is 1 and FENCE_ACTION acts, healthy unless breached; so MAVProxy says "fence
present", and "fence enabled" only when it is."""

CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)
"""What the vehicle does: GUIDED position and velocity setpoints in both forms
(`vehicles_sim.setpoints`), fence and rally plans (`vehicles_sim.fence`, `.rally`)."""

GUIDED_MODES = frozenset({CopterMode.AUTO, CopterMode.GUIDED, CopterMode.RTL, CopterMode.LAND})

Builder = Callable[[VehicleModel], mavlink.MAVLink_message | None]
"""None: nothing to send now (FENCE_STATUS without a fence on)."""


def heartbeat(v: VehicleModel) -> mavlink.MAVLink_message:
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    if v.mode in GUIDED_MODES:
        base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    if v.armed:
        base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    status = mavlink.MAV_STATE_ACTIVE if v.armed else mavlink.MAV_STATE_STANDBY
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base, int(v.mode),
        status, 3)


def global_position_int(v: VehicleModel) -> mavlink.MAVLink_message:
    lat, lon, alt = v.frame.to_geodetic(*v.position)
    ve, vn, vu = v.velocity
    return mavlink.MAVLink_global_position_int_message(
        time_boot_ms(v.sim_time), round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
        round(v.position[2] * 1000), round(vn * 100), round(ve * 100), round(-vu * 100),
        _heading_cdeg(v))


def local_position_ned(v: VehicleModel) -> mavlink.MAVLink_message:
    """NED metres and m/s from home (ArduPilot's EKF origin is home here)."""
    (east, north, up), (ve, vn, vu) = v.position, v.velocity
    return mavlink.MAVLink_local_position_ned_message(
        time_boot_ms(v.sim_time), north, east, -up, vn, ve, -vu)


def system_time(v: VehicleModel) -> mavlink.MAVLink_message:
    """Unix time from the host's clock (a GPS would give it), and the vehicle's boot time."""
    return mavlink.MAVLink_system_time_message(int(time.time() * 1e6), time_boot_ms(v.sim_time))


def timesync_reply(v: VehicleModel, ts1: int) -> mavlink.MAVLink_message:
    """The answer to a TIMESYNC request (tc1 = 0): our boot time in ns, their ts1 back."""
    return mavlink.MAVLink_timesync_message(int(v.sim_time * 1e9), ts1)


def gps_raw_int(v: VehicleModel) -> mavlink.MAVLink_message:
    lat, lon, alt = v.frame.to_geodetic(*v.position)
    speed = math.hypot(v.velocity[0], v.velocity[1])
    return mavlink.MAVLink_gps_raw_int_message(
        int(v.sim_time * 1e6), mavlink.GPS_FIX_TYPE_3D_FIX, round(lat * 1e7), round(lon * 1e7),
        round(alt * 1000), 80, 120, round(speed * 100), _course_cdeg(v), 14)


def attitude(v: VehicleModel) -> mavlink.MAVLink_message:
    yaw = math.radians(_heading_cdeg(v) / 100.0)
    return mavlink.MAVLink_attitude_message(time_boot_ms(v.sim_time), 0.0, 0.0,
                                            yaw if yaw <= math.pi else yaw - 2 * math.pi,
                                            0.0, 0.0, 0.0)


def vfr_hud(v: VehicleModel) -> mavlink.MAVLink_message:
    speed = math.hypot(v.velocity[0], v.velocity[1])
    throttle = 0 if v.landed else 50
    return mavlink.MAVLink_vfr_hud_message(speed, speed, round(_heading_cdeg(v) / 100) % 360,
                                           throttle, v.frame.alt0 + v.position[2], v.velocity[2])


def sys_status(v: VehicleModel) -> mavlink.MAVLink_message:
    volts = v.battery.voltage
    present = SENSORS | (FENCE if v.fences_present else 0)
    enabled = SENSORS | (FENCE if v.fence_on and v.params["FENCE_ACTION"] != 0 else 0)
    healthy = SENSORS | (0 if v.outside_fence else FENCE)
    return mavlink.MAVLink_sys_status_message(
        present, enabled, healthy, 100, round(volts * 1000), round(_current_a(v) * 100),
        round(v.battery.remaining_pct), 0, 0, 0, 0, 0, 0)


def battery_status(v: VehicleModel) -> mavlink.MAVLink_message:
    cell_mv = round(v.battery.voltage / 4 * 1000)
    cells = [cell_mv] * 4 + [65535] * 6
    used_mah = v.battery.used_j / 3600.0 / MAH_TO_WH  # the unit BATT_CAPACITY counts in
    return mavlink.MAVLink_battery_status_message(
        0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, 32767, cells,
        round(_current_a(v) * 100), round(used_mah), round(v.battery.used_j / 100),
        round(v.battery.remaining_pct), _time_remaining_s(v), charge_state(v), [0, 0, 0, 0],
        0, 0)


def charge_state(v: VehicleModel) -> int:
    """LOW at the failsafe level BATT_LOW_MAH (the vehicle is going home), CRITICAL at half
    of it, EMERGENCY when empty; OK above. BATT_LOW_MAH = 0 (failsafe off) keeps LOW and
    CRITICAL off, as ArduPilot's levels are off at 0."""
    pct, low = v.battery.remaining_pct, v.low_battery_pct
    if pct <= 0.0:
        return mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY
    if low > 0 and pct <= low / 2:
        return mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL
    if v.battery_low:
        return mavlink.MAV_BATTERY_CHARGE_STATE_LOW
    return mavlink.MAV_BATTERY_CHARGE_STATE_OK


def _time_remaining_s(v: VehicleModel) -> int:
    """Seconds to empty at the power drawn now (simulated seconds); 0 = not known (on the
    ground, disarmed), as MAVLink defines it."""
    if v.landed or not v.armed:
        return 0
    power = flight_power(math.hypot(v.velocity[0], v.velocity[1]), v.rotor)
    left_j = max(v.battery.capacity_j - v.battery.used_j, 0.0)
    return max(1, round(left_j / power)) if power > 0 else 0


def extended_sys_state(v: VehicleModel) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_extended_sys_state_message(
        mavlink.MAV_VTOL_STATE_UNDEFINED, int(v.landed_state))


def home_position(v: VehicleModel) -> mavlink.MAVLink_message:
    f = v.frame
    return mavlink.MAVLink_home_position_message(
        round(f.lat0 * 1e7), round(f.lon0 * 1e7), round(f.alt0 * 1000), 0.0, 0.0, 0.0,
        [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(v.sim_time * 1e6))


def mission_current(v: VehicleModel, seq: int | None = None) -> mavlink.MAVLink_message:
    """seq (now, or as of an earlier event) and total per MAVLink: home (item 0) is not
    counted, so on the last item seq == total."""
    total = len(v.mission) - 1 if len(v.mission) > 1 else 65535
    current = v.current_seq if seq is None else seq
    return mavlink.MAVLink_mission_current_message(current, total, int(v.mission_state), 0)


def fence_status(v: VehicleModel) -> mavlink.MAVLink_message | None:
    """FENCE_STATUS while a fence is on, as ArduCopter sends it: breached now, breaches so
    far, the kind (boundary over altitude), the boot time of the first of the latest run;
    no avoidance is modelled, so nothing mitigates."""
    if not v.fence_on:
        return None
    breaches = v.fence_breaches
    kind = (mavlink.FENCE_BREACH_BOUNDARY if breaches & (FENCE_CIRCLE_BIT | FENCE_POLYGON_BIT)
            else mavlink.FENCE_BREACH_MAXALT if breaches & FENCE_ALT_MAX_BIT
            else mavlink.FENCE_BREACH_NONE)
    return mavlink.MAVLink_fence_status_message(
        int(breaches != 0), v.fence_breach_count, kind, time_boot_ms(v.fence_breach_time),
        mavlink.FENCE_MITIGATE_NONE)


def autopilot_version(v: VehicleModel, uid: int) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_autopilot_version_message(
        CAPABILITIES, 0x04050000 | 0xFF, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, uid)


def _heading_cdeg(v: VehicleModel) -> int:
    """Where the vehicle points (`VehicleModel.heading_deg`), cdeg."""
    return round(v.heading_deg * 100) % 36000


def _course_cdeg(v: VehicleModel) -> int:
    """Where it moves (GPS_RAW_INT's course over ground), cdeg; 0 standing still."""
    ve, vn, _ = v.velocity
    if ve == 0.0 and vn == 0.0:
        return 0
    return round(course_deg(ve, vn) * 100) % 36000


def _current_a(v: VehicleModel) -> float:
    if v.landed or not v.armed:
        return 0.0
    speed = math.hypot(v.velocity[0], v.velocity[1])
    return flight_power(speed, v.rotor) / v.battery.voltage


STREAMS: dict[int, tuple[Builder, float]] = {
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: (global_position_int, 5.0),
    mavlink.MAVLINK_MSG_ID_ATTITUDE: (attitude, 4.0),
    mavlink.MAVLINK_MSG_ID_VFR_HUD: (vfr_hud, 2.0),
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: (sys_status, 1.0),
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: (battery_status, 1.0),
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: (extended_sys_state, 1.0),
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: (gps_raw_int, 1.0),
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: (mission_current, 1.0),
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: (home_position, 0.5),
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: (local_position_ned, 2.0),
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: (system_time, 0.5),
    mavlink.MAVLINK_MSG_ID_FENCE_STATUS: (fence_status, 1.0),
}
"""Streamed messages with their default rates, Hz (SET_MESSAGE_INTERVAL changes them)."""


class StreamSchedule:
    """When each stream is next due, in wall seconds; an interval of 0 means off."""

    def __init__(self, rates_hz: dict[int, float] | None = None):
        self.intervals: dict[int, float] = {
            msg_id: 1.0 / rate for msg_id, (_, rate) in STREAMS.items()}
        for msg_id, rate in (rates_hz or {}).items():
            self.set_rate(msg_id, rate)
        self._due: dict[int, float] = dict.fromkeys(STREAMS, 0.0)

    def set_rate(self, msg_id: int, rate_hz: float) -> bool:
        if msg_id not in STREAMS:
            return False
        self.intervals[msg_id] = 1.0 / rate_hz if rate_hz > 0 else 0.0
        return True

    def set_interval_us(self, msg_id: int, interval_us: float) -> bool:
        """SET_MESSAGE_INTERVAL semantics: -1 off, 0 default, else microseconds."""
        if msg_id not in STREAMS:
            return False
        if interval_us < 0:
            return self.set_rate(msg_id, 0.0)
        if interval_us == 0:
            return self.set_rate(msg_id, STREAMS[msg_id][1])
        return self.set_rate(msg_id, 1e6 / interval_us)

    def interval_us(self, msg_id: int) -> int:
        if msg_id not in STREAMS:
            return 0
        interval = self.intervals[msg_id]
        return round(interval * 1e6) if interval > 0 else -1

    def due(self, wall: float) -> list[int]:
        """Streams due at `wall`, each moved to its next slot (never bunching after a stall)."""
        ready = []
        for msg_id, interval in self.intervals.items():
            if interval > 0 and wall >= self._due[msg_id]:
                ready.append(msg_id)
                following = self._due[msg_id] + interval
                self._due[msg_id] = following if following > wall else wall + interval
        return ready
