"""The vehicle's MAVLink endpoint over loopback with a pymavlink ground station.

Negative cases (legacy MISSION_REQUEST, too many items, unknown frames/commands), transfers
under 20 % loss, telemetry rates, parameters, ports, and failsafes seen by the client.
"""

from __future__ import annotations

import socket
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.conftest import free_udp_port, free_udp_port_block
from vehicles_sim.faults import FaultSpec
from vehicles_sim.groundstation import GroundStation
from vehicles_sim.mission import MissionItem
from vehicles_sim.modes import CopterMode
from vehicles_sim.params import PARAM_SPECS
from vehicles_sim.swarm import Swarm, SwarmConfig

MISSION = mavlink.MAV_MISSION_TYPE_MISSION


def config(**overrides) -> SwarmConfig:
    """Ephemeral listening ports; fixed destinations on free ports nobody listens on."""
    base = dict(vehicles=1, speedup=20.0, listen_base_port=0,
                offboard_base_port=free_udp_port_block(4), gcs_port=free_udp_port())
    return SwarmConfig(**{**base, **overrides})


def mission(swarm: Swarm, count: int, sysid: int = 1) -> list[MissionItem]:
    frame = swarm.vehicles[sysid - 1].model.frame
    lat, lon = round(frame.lat0 * 1e7), round(frame.lon0 * 1e7)
    items = [MissionItem(0, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, x=lat,
                         y=lon),
             MissionItem(1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                         mavlink.MAV_CMD_NAV_TAKEOFF, z=10.0)]
    items += [MissionItem(seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                          mavlink.MAV_CMD_NAV_WAYPOINT, param1=float(seq % 3),
                          x=lat + 37 * seq, y=lon - 11 * seq, z=20.0 + seq / 8)
              for seq in range(2, count)]
    return items


@pytest.fixture
def swarm():
    with Swarm(config()) as running:
        yield running


@pytest.fixture
def gcs(swarm):
    with GroundStation(swarm.addresses[0]) as station:
        station.heartbeat()
        yield station


def test_heartbeat_says_ardupilot_quadrotor_with_sysids_from_one():
    with Swarm(config(vehicles=2)) as two:
        for sysid, address in enumerate(two.addresses, start=1):
            with GroundStation(address, target_system=sysid) as station:
                station.heartbeat()
                beat = station.recv(["HEARTBEAT"])
                assert beat is not None and beat.get_srcComponent() == 1
                assert beat.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
                assert beat.type == mavlink.MAV_TYPE_QUADROTOR
                assert beat.custom_mode == CopterMode.STABILIZE
                assert beat.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def test_vehicle_i_sends_to_its_offboard_port_and_the_gcs_port():
    offboard, gcs_port = free_udp_port_block(2), free_udp_port()
    listeners = []
    for port in (offboard + 1, gcs_port):
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", port))
        sock.settimeout(0.2)
        listeners.append(sock)
    with Swarm(config(vehicles=2, offboard_base_port=offboard, gcs_port=gcs_port)):
        time.sleep(1.5)
    parser = mavlink.MAVLink(None)
    seen = []
    for sock in listeners:
        sysids = set()
        try:
            while True:
                data = sock.recv(4096)
                sysids |= {m.get_srcSystem() for m in parser.parse_buffer(data) or []}
        except TimeoutError:
            pass
        sock.close()
        seen.append(sysids)
    assert seen == [{2}, {1, 2}]


def test_upload_and_download_50_items_identically(swarm, gcs):
    items = mission(swarm, 50)
    assert gcs.upload(items) == mavlink.MAV_MISSION_ACCEPTED
    assert gcs.download() == items


def test_legacy_mission_request_is_refused(swarm, gcs):
    assert gcs.upload(mission(swarm, 5)) == mavlink.MAV_MISSION_ACCEPTED
    gcs.send(mavlink.MAVLink_mission_request_list_message(1, 1, MISSION))
    assert gcs.recv(["MISSION_COUNT"]).count == 5
    gcs.send(mavlink.MAVLink_mission_request_message(1, 1, 0, MISSION))
    reply = gcs.recv(["MISSION_ACK", "MISSION_ITEM", "MISSION_ITEM_INT"])
    assert reply.get_type() == "MISSION_ACK"
    assert reply.type == mavlink.MAV_MISSION_UNSUPPORTED


def test_too_many_items_get_no_space():
    with Swarm(config(capacity=20)) as small, GroundStation(small.addresses[0]) as station:
        station.send(mavlink.MAVLink_mission_count_message(1, 1, 21, MISSION))
        ack = station.recv(["MISSION_ACK", "MISSION_REQUEST_INT"])
        assert ack.get_type() == "MISSION_ACK" and ack.type == mavlink.MAV_MISSION_NO_SPACE
        assert station.upload(mission(small, 20)) == mavlink.MAV_MISSION_ACCEPTED


@pytest.mark.parametrize(
    ("frame", "command", "result"),
    [
        (mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, mavlink.MAV_CMD_NAV_WAYPOINT,
         mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
        (mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_LOITER_TURNS,
         mavlink.MAV_MISSION_UNSUPPORTED),
    ],
)
def test_items_it_cannot_fly_are_refused_and_the_old_mission_kept(swarm, gcs, frame, command,
                                                                  result):
    good = mission(swarm, 4)
    assert gcs.upload(good) == mavlink.MAV_MISSION_ACCEPTED
    bad = [*good[:2], MissionItem(2, frame, command, x=good[0].x, y=good[0].y, z=10.0)]
    assert gcs.upload(bad) == result
    assert gcs.download() == good


def test_clear_all_empties_the_mission(swarm, gcs):
    assert gcs.upload(mission(swarm, 6)) == mavlink.MAV_MISSION_ACCEPTED
    gcs.send(mavlink.MAVLink_mission_clear_all_message(1, 1, MISSION))
    assert gcs.recv(["MISSION_ACK"]).type == mavlink.MAV_MISSION_ACCEPTED
    assert gcs.download() == []


def test_vehicle_re_requests_a_missing_item_then_cancels():
    with Swarm(config(request_timeout_s=0.1)) as quick, \
            GroundStation(quick.addresses[0]) as station:
        station.send(mavlink.MAVLink_mission_count_message(1, 1, 3, MISSION))
        requests = []
        while (msg := station.recv(["MISSION_REQUEST_INT", "MISSION_ACK"], 1.5)) is not None:
            if msg.get_type() == "MISSION_ACK":
                break
            requests.append(msg.seq)
        assert requests == [0] * 6
        assert msg.type == mavlink.MAV_MISSION_OPERATION_CANCELLED


@pytest.mark.slow
def test_mission_transfers_complete_under_20_percent_loss_each_way():
    faults = FaultSpec(drop_in=0.2, drop_out=0.2, delay_s=0.002, jitter_s=0.004, seed=3)
    with Swarm(config(faults=faults, request_timeout_s=0.05)) as lossy, \
            GroundStation(lossy.addresses[0]) as station:
        items = mission(lossy, 50)
        assert station.upload(items, timeout_s=40.0, retry_s=0.1) == \
            mavlink.MAV_MISSION_ACCEPTED
        assert station.download(timeout_s=40.0, retry_s=0.05) == items


def test_unknown_command_gets_unsupported(gcs):
    assert gcs.command(31010) == mavlink.MAV_RESULT_UNSUPPORTED
    assert gcs.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 13) == mavlink.MAV_RESULT_UNSUPPORTED


def test_request_message_answers_autopilot_version_and_home(swarm, gcs):
    assert gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE,
                       mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == mavlink.MAV_RESULT_ACCEPTED
    version = gcs.recv(["AUTOPILOT_VERSION"])
    assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE,
                       mavlink.MAVLINK_MSG_ID_HOME_POSITION) == mavlink.MAV_RESULT_ACCEPTED
    home = gcs.recv(["HOME_POSITION"])
    frame = swarm.vehicles[0].model.frame
    assert (home.latitude, home.longitude, home.altitude) == \
        (round(frame.lat0 * 1e7), round(frame.lon0 * 1e7), round(frame.alt0 * 1000))
    assert gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 12345) == mavlink.MAV_RESULT_UNSUPPORTED


def count_messages(gcs: GroundStation, kind: str, seconds: float) -> int:
    end, count = time.monotonic() + seconds, 0
    while (left := end - time.monotonic()) > 0:
        if gcs.recv([kind], left) is not None:
            count += 1
    return count


def test_set_message_interval_changes_the_position_rate(gcs):
    gpi = mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    assert gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, gpi, 50_000) == \
        mavlink.MAV_RESULT_ACCEPTED
    gcs.recv(["GLOBAL_POSITION_INT"])
    assert 16 <= count_messages(gcs, "GLOBAL_POSITION_INT", 1.0) <= 22
    assert gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, gpi, -1) == \
        mavlink.MAV_RESULT_ACCEPTED
    time.sleep(0.1)
    assert count_messages(gcs, "GLOBAL_POSITION_INT", 0.5) == 0


def test_time_boot_ms_runs_at_the_speedup(gcs):
    stamps = []
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        msg = gcs.recv(["GLOBAL_POSITION_INT"], 0.5)
        stamps.append((time.monotonic(), msg.time_boot_ms))
    (wall0, ms0), (wall1, ms1) = stamps[1], stamps[-1]
    assert ms1 - ms0 == pytest.approx((wall1 - wall0) * 20.0 * 1000, rel=0.2)


def test_parameters_list_read_and_set(gcs):
    gcs.send(mavlink.MAVLink_param_request_list_message(1, 1))
    names = {gcs.recv(["PARAM_VALUE"]).param_id for _ in PARAM_SPECS}
    assert names == {spec.name for spec in PARAM_SPECS}
    gcs.send(mavlink.MAVLink_param_set_message(1, 1, b"RTL_ALT", 3500.0,
                                               mavlink.MAV_PARAM_TYPE_REAL32))
    assert gcs.recv(["PARAM_VALUE"]).param_value == 3500.0
    gcs.send(mavlink.MAVLink_param_set_message(1, 1, b"RTL_ALT", -400.0,
                                               mavlink.MAV_PARAM_TYPE_REAL32))
    assert gcs.recv(["PARAM_VALUE"]).param_value == 3500.0
    gcs.send(mavlink.MAVLink_param_request_read_message(1, 1, b"RTL_ALT", -1))
    assert gcs.recv(["PARAM_VALUE"]).param_value == 3500.0


def take_off(gcs: GroundStation, alt: float = 10.0) -> None:
    assert gcs.command(mavlink.MAV_CMD_DO_SET_MODE, 1, CopterMode.GUIDED) == \
        mavlink.MAV_RESULT_ACCEPTED
    assert gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    assert gcs.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt) == \
        mavlink.MAV_RESULT_ACCEPTED


def is_rtl(msg: mavlink.MAVLink_message) -> bool:
    return msg.custom_mode == CopterMode.RTL


def test_battery_drained_triggers_rtl_seen_by_the_client():
    params = {"BATT_CAPACITY": 65.0, "BATT_LOW_MAH": 39.0}  # 1 Wh, failsafe at 60 %
    with Swarm(config(params=params, speedup=50.0)) as swarm, \
            GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        take_off(gcs)
        text = gcs.recv(["STATUSTEXT"], 5.0, lambda m: m.text.startswith("Failsafe"))
        assert text.text == "Failsafe: battery, returning to launch"
        assert gcs.recv(["HEARTBEAT"], 2.0, is_rtl) is not None
        status = gcs.recv(["SYS_STATUS"], 2.0)
        assert status.battery_remaining <= 60
        assert swarm.reports()[0].failsafe == "battery"


def test_lost_gcs_heartbeat_triggers_rtl_after_the_set_time():
    with Swarm(config(params={"FS_GCS_ENABLE": 1.0, "FS_GCS_TIMEOUT": 1.0})) as swarm, \
            GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        take_off(gcs)
        for _ in range(4):
            time.sleep(0.4)
            gcs.heartbeat()
        assert swarm.reports()[0].mode == "GUIDED"
        silent = time.monotonic()
        assert gcs.recv(["HEARTBEAT"], 4.0, is_rtl) is not None
        assert 1.0 <= time.monotonic() - silent <= 2.5
        assert swarm.reports()[0].failsafe == "gcs"


def test_command_int_is_handled_like_command_long(gcs):
    def command_int(command: int, param1: float = 0.0, param2: float = 0.0) -> int:
        gcs.send(mavlink.MAVLink_command_int_message(
            1, 1, mavlink.MAV_FRAME_GLOBAL_INT, command, 0, 0, param1, param2, 0, 0, 0, 0, 0))
        return gcs.recv(["COMMAND_ACK"], 2.0, lambda m: m.command == command).result

    assert command_int(mavlink.MAV_CMD_DO_SET_MODE, 1, CopterMode.LOITER) == \
        mavlink.MAV_RESULT_ACCEPTED
    assert gcs.recv(["HEARTBEAT"], 2.0, lambda m: m.custom_mode == CopterMode.LOITER)
    assert command_int(31011) == mavlink.MAV_RESULT_UNSUPPORTED


def test_set_current_is_reported_in_mission_current(swarm, gcs):
    assert gcs.upload(mission(swarm, 8)) == mavlink.MAV_MISSION_ACCEPTED
    gcs.send(mavlink.MAVLink_mission_set_current_message(1, 1, 5))
    current = gcs.recv(["MISSION_CURRENT"], 2.0, lambda m: m.seq == 5)
    assert current is not None and current.total == 7
    assert current.mission_state == mavlink.MISSION_STATE_NOT_STARTED


def test_stopping_a_stopped_swarm_is_harmless():
    swarm = Swarm(SwarmConfig(vehicles=1, listen_base_port=0, offboard_base_port=None,
                              gcs_port=None)).start()
    swarm.stop()
    swarm.stop()
