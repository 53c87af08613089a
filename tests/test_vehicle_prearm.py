"""Pre-arm checks as ArduCopter makes them (issue 16, item 4), seen from a pymavlink client:
arming is refused below the battery failsafe or outside the fence, with the reason in a
"PreArm:" STATUSTEXT, and ARMING_CHECK = 0 turns the checks off; AUTO arms and takes off
only as AUTO_OPTIONS allows."""

from __future__ import annotations

import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.test_vehicle_mavlink import config
from tests.test_vehicle_model import home_item, takeoff_item, waypoint
from vehicles_sim.groundstation import GroundStation
from vehicles_sim.modes import CopterMode
from vehicles_sim.swarm import Swarm
from vehicles_sim.vehicle import VehicleModel

ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM


def prearm_text(gcs: GroundStation) -> str | None:
    msg = gcs.recv(["STATUSTEXT"], 2.0, lambda m: m.text.startswith("PreArm"))
    if msg is None:
        return None
    assert msg.severity == mavlink.MAV_SEVERITY_CRITICAL
    return msg.text


def set_param(gcs: GroundStation, name: str, value: float) -> None:
    gcs.send(mavlink.MAVLink_param_set_message(1, 1, name.encode(), value,
                                               mavlink.MAV_PARAM_TYPE_REAL32))
    assert gcs.recv(["PARAM_VALUE"], 2.0, lambda m: m.param_id == name) is not None


def test_arming_is_refused_below_the_battery_failsafe_and_says_why() -> None:
    with Swarm(config()) as swarm, \
            GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        battery = swarm.vehicles[0].model.battery
        battery.used_j = 0.84 * battery.capacity_j  # 16 % left, the leader
        assert gcs.command(ARM, 1) == mavlink.MAV_RESULT_DENIED
        assert prearm_text(gcs) == "PreArm: Battery 16% at or below failsafe 20%"
        set_param(gcs, "ARMING_CHECK", 0)
        assert gcs.command(ARM, 1) == mavlink.MAV_RESULT_ACCEPTED


def test_arming_is_refused_outside_the_fence() -> None:
    with Swarm(config(params={"FENCE_ENABLE": 1.0, "FENCE_RADIUS": 50.0})) as swarm, \
            GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        assert gcs.command(ARM, 1) == mavlink.MAV_RESULT_ACCEPTED  # at home, inside
        assert gcs.command(ARM, 0) == mavlink.MAV_RESULT_ACCEPTED
        swarm.vehicles[0].model.position = (80.0, 0.0, 0.0)  # carried out of the fence
        assert gcs.command(ARM, 1) == mavlink.MAV_RESULT_DENIED
        assert prearm_text(gcs) == "PreArm: Vehicle breaching Circle fence"


def in_auto(swarm: Swarm) -> VehicleModel:
    """Vehicle 1 in AUTO on the ground with a takeoff-and-waypoint mission stored."""
    model = swarm.vehicles[0].model
    model.replace_mission([home_item(), takeoff_item(10.0), waypoint(2, 50.0, 0.0, 10.0)])
    assert model.set_mode(CopterMode.AUTO)
    return model


def took_off(model: VehicleModel, within_s: float = 3.0) -> bool:
    deadline = time.monotonic() + within_s
    while model.position[2] == 0.0 and time.monotonic() < deadline:
        time.sleep(0.05)
    return model.position[2] > 0.0


def test_auto_is_not_an_arming_mode_unless_auto_options_allows_it() -> None:
    with Swarm(config()) as swarm, GroundStation(swarm.addresses[0]) as gcs:
        in_auto(swarm)
        gcs.heartbeat()
        assert gcs.command(ARM, 1) == mavlink.MAV_RESULT_DENIED
        said = gcs.recv(["STATUSTEXT"], 2.0, lambda m: m.text.startswith("Arm"))
        assert said is not None and said.text == "Arm: Mode not armable"
        assert not swarm.vehicles[0].model.armed


def test_armed_in_auto_the_mission_waits_for_mission_start() -> None:
    """AUTO_OPTIONS 1 lets it arm; without bit 2 (take off without throttle) an ArduCopter
    sits on the ground until the pilot raises the throttle, or a GCS sends MISSION_START."""
    with Swarm(config(params={"AUTO_OPTIONS": 1.0})) as swarm, \
            GroundStation(swarm.addresses[0]) as gcs:
        model = in_auto(swarm)
        gcs.heartbeat()
        assert gcs.command(ARM, 1) == mavlink.MAV_RESULT_ACCEPTED
        assert not took_off(model, 0.5) and model.armed
        assert gcs.command(mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_ACCEPTED
        assert took_off(model) and model.mode == CopterMode.AUTO


def test_auto_options_3_arms_and_takes_off_in_auto() -> None:
    with Swarm(config(params={"AUTO_OPTIONS": 3.0})) as swarm, \
            GroundStation(swarm.addresses[0]) as gcs:
        model = in_auto(swarm)
        gcs.heartbeat()
        assert gcs.command(ARM, 1) == mavlink.MAV_RESULT_ACCEPTED
        assert took_off(model)
