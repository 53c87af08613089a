"""Pre-arm checks as ArduCopter makes them (issue 16, item 4), seen from a pymavlink client:
arming is refused below the battery failsafe or outside the fence, with the reason in a
"PreArm:" STATUSTEXT, and ARMING_CHECK = 0 turns the checks off."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.test_vehicle_mavlink import config
from vehicles_sim.groundstation import GroundStation
from vehicles_sim.swarm import Swarm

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
    with Swarm(config(params={"BATT_CAP_WH": 10.0})) as swarm, \
            GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        battery = swarm.vehicles[0].model.battery
        battery.used_j = 0.84 * battery.capacity_j  # 16 % left, the leader
        assert gcs.command(ARM, 1) == mavlink.MAV_RESULT_DENIED
        assert prearm_text(gcs) == "PreArm: Battery 16% at or below failsafe 20%"
        set_param(gcs, "ARMING_CHECK", 0)
        assert gcs.command(ARM, 1) == mavlink.MAV_RESULT_ACCEPTED


def test_arming_is_refused_outside_the_fence() -> None:
    with Swarm(config(params={"FENCE_RADIUS": 50.0})) as swarm, \
            GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        assert gcs.command(ARM, 1) == mavlink.MAV_RESULT_ACCEPTED  # at home, inside
        assert gcs.command(ARM, 0) == mavlink.MAV_RESULT_ACCEPTED
        swarm.vehicles[0].model.position = (80.0, 0.0, 0.0)  # carried out of the fence
        assert gcs.command(ARM, 1) == mavlink.MAV_RESULT_DENIED
        assert prearm_text(gcs) == "PreArm: Vehicle outside fence (80 m > 50 m)"
