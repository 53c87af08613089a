"""Hostile MAVLink on loopback (issue 17, cases 1-3): no packet freezes a vehicle, silences
it, or is taken for something it is not. Each test failed on the code before the fix."""

from __future__ import annotations

import math
import socket
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.test_vehicle_mavlink import config, mission, take_off
from vehicles_sim.groundstation import GroundStation
from vehicles_sim.mission import MissionItem
from vehicles_sim.swarm import Swarm

NAN, INF = math.nan, math.inf
ACCEPTED, DENIED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED


def positions(gcs: GroundStation, seconds: float) -> int:
    deadline, seen = time.monotonic() + seconds, 0
    while (left := deadline - time.monotonic()) > 0:
        seen += gcs.recv(["GLOBAL_POSITION_INT"], left) is not None
    return seen


def test_a_nan_reposition_is_denied_and_every_vehicle_keeps_reporting() -> None:
    """Case 1: DO_REPOSITION with NaN lat/lon in GUIDED was accepted, put NaN into the
    position, and the shared ticker died: no heartbeat or position from any vehicle."""
    with Swarm(config(vehicles=2)) as swarm, \
            GroundStation(swarm.addresses[0]) as one, \
            GroundStation(swarm.addresses[1], target_system=2) as two:
        one.heartbeat()
        two.heartbeat()
        take_off(one)
        for lat, lon in ((NAN, NAN), (INF, 8.5), (47.4, NAN), (91.0, 8.5)):
            assert one.command(mavlink.MAV_CMD_DO_REPOSITION, -1, 0, 0, NAN, lat, lon,
                               20.0) == DENIED
        assert math.isfinite(swarm.vehicles[0].model.position[0])
        assert positions(one, 1.0) >= 2 and positions(two, 1.0) >= 2


def test_a_vehicle_whose_tick_raises_does_not_stop_the_others() -> None:
    """Whatever a vehicle's fault, the ticker steps the rest: heartbeats keep coming."""
    with Swarm(config(vehicles=2)) as swarm, \
            GroundStation(swarm.addresses[1], target_system=2) as two:
        two.heartbeat()

        def broken(wall: float) -> None:
            raise RuntimeError("vehicle 1 is broken")

        swarm.vehicles[0].tick = broken  # type: ignore[method-assign]
        assert two.recv(["HEARTBEAT"], 3.0) is not None
        assert positions(two, 1.0) >= 2


def test_garbage_from_one_socket_does_not_eat_another_clients_frames() -> None:
    """Case 2: one parser served every sender, so a lone 0xFD (a MAVLink 2 start byte)
    from any socket swallowed the next frames of every client."""
    with Swarm(config()) as swarm, GroundStation(swarm.addresses[0]) as gcs, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as attacker:
        gcs.heartbeat()
        answered = 0
        for _ in range(20):
            attacker.sendto(b"\xfd", swarm.addresses[0])
            answered += gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE,
                                    mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                    timeout_s=1.0) == ACCEPTED
        assert answered == 20


COMMANDS_WITH_BAD_PARAMS = [
    (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (NAN,), mavlink.MAV_RESULT_UNSUPPORTED),
    (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, NAN), ACCEPTED),  # a plain disarm on the ground
    (mavlink.MAV_CMD_DO_SET_MODE, (NAN, 4.0), DENIED),
    (mavlink.MAV_CMD_DO_SET_MODE, (1.0, INF), DENIED),
    (mavlink.MAV_CMD_MISSION_START, (NAN,), DENIED),
    (mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, (INF,), DENIED),
    (mavlink.MAV_CMD_DO_CHANGE_SPEED, (0.0, NAN), DENIED),
    (mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, NAN), DENIED),
    (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (NAN, 1e5), DENIED),
    (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
     (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, NAN), DENIED),
    (mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, (INF,), DENIED),
    (mavlink.MAV_CMD_REQUEST_MESSAGE, (NAN,), DENIED),
]


@pytest.mark.parametrize(("command", "params", "result"), COMMANDS_WITH_BAD_PARAMS)
def test_every_command_with_nan_or_inf_parameters_is_answered(
        command: int, params: tuple[float, ...], result: int) -> None:
    """Case 3: nine of these got no COMMAND_ACK at all (the handler raised), ARM with
    param1 = NaN was taken as a disarm and ACCEPTED, and a NaN interval turned the position
    stream off."""
    with Swarm(config()) as swarm, GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        assert gcs.command(command, *params) == result
        assert not swarm.vehicles[0].model.armed
        assert positions(gcs, 1.0) >= 2, "the position stream must still run"


def test_a_command_for_another_component_is_not_for_the_autopilot() -> None:
    """Case 3: target_component was ignored, so a command for component 42 armed."""
    with Swarm(config()) as swarm, GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        gcs.send(mavlink.MAVLink_command_long_message(
            1, 42, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
        assert gcs.recv(["COMMAND_ACK"], 1.0) is None
        assert not swarm.vehicles[0].model.armed
        assert gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED  # component 1


@pytest.mark.parametrize(("param1", "param2", "answer"), [
    (INF, 0.0, mavlink.MAV_MISSION_INVALID_PARAM1),
    (NAN, 0.0, mavlink.MAV_MISSION_INVALID_PARAM1),
    (0.0, NAN, mavlink.MAV_MISSION_INVALID_PARAM2),
    (0.0, -5.0, mavlink.MAV_MISSION_INVALID_PARAM2),
    (0.0, INF, mavlink.MAV_MISSION_INVALID_PARAM2),
])
def test_a_waypoint_with_a_bad_hold_or_radius_is_refused_and_the_old_mission_kept(
        param1: float, param2: float, answer: int) -> None:
    """Case 3: hold = inf and a NaN or negative acceptance radius were ACCEPTED."""
    with Swarm(config()) as swarm, GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        good = mission(swarm, 4)
        assert gcs.upload(good) == mavlink.MAV_MISSION_ACCEPTED
        bad = [*good[:3], MissionItem(3, good[3].frame, good[3].command, param1=param1,
                                      param2=param2, x=good[3].x, y=good[3].y, z=good[3].z)]
        assert gcs.upload(bad) == answer
        assert gcs.download() == good
