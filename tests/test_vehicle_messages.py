"""Messages ArduCopter sends that ground stations use (issue 16, item 5), from a pymavlink
client: TIMESYNC answered, SYSTEM_TIME and LOCAL_POSITION_NED streamed and consistent with
the vehicle's other telemetry."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.test_vehicle_guided import fly_until
from tests.test_vehicle_mavlink import config, take_off
from vehicles_sim.groundstation import GroundStation
from vehicles_sim.swarm import Swarm


def test_timesync_system_time_and_local_position() -> None:
    with Swarm(config(speedup=20.0)) as swarm, GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        gcs.send(mavlink.MAVLink_timesync_message(0, 123_456_789))
        reply = gcs.recv(["TIMESYNC"], 2.0)
        assert reply is not None and reply.ts1 == 123_456_789
        boot = gcs.recv(["SYSTEM_TIME"], 4.0)
        assert boot is not None
        assert boot.time_unix_usec / 1e6 == pytest.approx(time.time(), abs=5.0)
        # tc1 is the vehicle's boot clock (ns), the one SYSTEM_TIME's time_boot_ms counts.
        assert 0 < reply.tc1 / 1e6 <= boot.time_boot_ms
        take_off(gcs)
        frame = swarm.vehicles[0].model.frame
        assert fly_until(gcs, frame, (0.0, 0.0, 10.0), 5.0) < 1.0
        ned = gcs.recv(["LOCAL_POSITION_NED"], 3.0)
        assert ned is not None
        assert ned.z == pytest.approx(-10.0, abs=1.0)
        assert abs(ned.x) < 0.5 and abs(ned.y) < 0.5
