"""Parameters under ArduCopter's names, stored per vehicle (issue 16, item 4): a PARAM_SET is
kept across restarts, MAV_CMD_PREFLIGHT_STORAGE stores, reloads and resets, and MAVProxy
reads the stored file as its own parameter file."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.test_mavproxy import mavproxy
from tests.test_vehicle_mavlink import config
from tests.test_vehicle_prearm import set_param
from vehicles_sim.groundstation import GroundStation
from vehicles_sim.params import SPECS_BY_NAME, Params
from vehicles_sim.swarm import Swarm, param_file

STORAGE = mavlink.MAV_CMD_PREFLIGHT_STORAGE
ACCEPTED, DENIED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED


def read_param(gcs: GroundStation, name: str) -> float:
    gcs.send(mavlink.MAVLink_param_request_read_message(1, 1, name.encode(), -1))
    msg = gcs.recv(["PARAM_VALUE"], 2.0, lambda m: m.param_id == name)
    assert msg is not None
    return msg.param_value


def test_the_model_reads_arducopter_units_in_si() -> None:
    params = Params({"WPNAV_SPEED": 1250.0, "RTL_ALT": 3000.0})
    assert params.si("WPNAV_SPEED") == 12.5
    assert params.si("RTL_ALT") == 30.0
    assert params.si("FENCE_RADIUS") == SPECS_BY_NAME["FENCE_RADIUS"].default  # metres already


def test_a_set_parameter_survives_a_restart(tmp_path: Path) -> None:
    with Swarm(config(params_dir=tmp_path)) as swarm, GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        set_param(gcs, "RTL_ALT", 4200.0)
    assert "RTL_ALT 4200\n" in param_file(tmp_path, 1).read_text()
    with Swarm(config(params_dir=tmp_path)) as swarm, GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        assert read_param(gcs, "RTL_ALT") == 4200.0
        assert swarm.vehicles[0].model.params.si("RTL_ALT") == 42.0


def test_preflight_storage_resets_reloads_and_stores(tmp_path: Path) -> None:
    store = param_file(tmp_path, 1)
    with Swarm(config(params_dir=tmp_path)) as swarm, GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        set_param(gcs, "WPNAV_SPEED", 1500.0)
        assert gcs.command(STORAGE, 2) == ACCEPTED  # defaults, stored
        assert read_param(gcs, "WPNAV_SPEED") == 1000.0
        assert "WPNAV_SPEED 1000\n" in store.read_text()
        store.write_text("# edited by hand\nWPNAV_SPEED,1800\nNO_SUCH 3\nRTL_ALT 1e9\n")
        assert gcs.command(STORAGE, 0) == ACCEPTED  # reload: good lines taken, bad skipped
        assert read_param(gcs, "WPNAV_SPEED") == 1800.0
        assert read_param(gcs, "RTL_ALT") == 1500.0
        assert gcs.command(STORAGE, 1) == ACCEPTED
        assert "WPNAV_SPEED 1800\n" in store.read_text()
        assert gcs.command(STORAGE, 7) == mavlink.MAV_RESULT_UNSUPPORTED


def test_storage_is_refused_without_a_store_or_while_armed(tmp_path: Path) -> None:
    with Swarm(config()) as swarm, GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        assert gcs.command(STORAGE, 1) == DENIED
    with Swarm(config(params_dir=tmp_path)) as swarm, GroundStation(swarm.addresses[0]) as gcs:
        gcs.heartbeat()
        assert gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
        assert gcs.command(STORAGE, 0) == DENIED


def test_a_start_up_parameter_wins_over_the_stored_one(tmp_path: Path) -> None:
    param_file(tmp_path, 1).write_text("RTL_ALT 4000\nWPNAV_SPEED 1200\n")
    with Swarm(config(params_dir=tmp_path, params={"RTL_ALT": 2500.0})) as swarm:
        params = swarm.vehicles[0].model.params
        assert params["RTL_ALT"] == 2500.0 and params["WPNAV_SPEED"] == 1200.0


def test_mavproxy_loads_a_stored_parameter_file_into_another_vehicle(tmp_path: Path) -> None:
    """The store is MAVProxy's own "NAME VALUE" format: `param load` of it sets every value
    that differs on a vehicle that has no store."""
    saved = Params({"RTL_ALT": 3300.0, "FENCE_RADIUS": 450.0})
    saved.save(tmp_path / "saved.parm")
    with Swarm(config()) as swarm:
        model = swarm.vehicles[0].model
        argv = mavproxy(swarm.addresses[0][1], "repeat add 3 param load saved.parm")
        proc = subprocess.Popen(argv, cwd=tmp_path, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        try:
            deadline = time.monotonic() + 40.0
            while time.monotonic() < deadline and not (
                    model.params["RTL_ALT"] == 3300.0 and model.params["FENCE_RADIUS"] == 450.0):
                time.sleep(0.2)
        finally:
            proc.terminate()
            proc.wait(timeout=10)
        assert model.params["RTL_ALT"] == 3300.0 and model.params["FENCE_RADIUS"] == 450.0
