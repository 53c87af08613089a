"""MAVLink 2 signing on the vehicles (issue 16, item 3), with pymavlink's own signing as the
client: the right key commands a vehicle, no key or a wrong one is ignored, a replayed frame
is dropped, SETUP_SIGNING is taken from a signed link only, and the vehicle signs."""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from swarmctl.cli import main
from tests.test_vehicle_mavlink import config
from vehicles_sim.signing import EPOCH_2015, load_signing_key, now_stamp
from vehicles_sim.swarm import Swarm

KEY, OTHER = os.urandom(32), os.urandom(32)


@pytest.fixture(autouse=True)
def mavlink2(monkeypatch: pytest.MonkeyPatch):
    """Signing is MAVLink 2 only; mavutil picks its protocol from MAVLINK20 (default 1.0)."""
    monkeypatch.setenv("MAVLINK20", "1")
    mavutil.set_dialect("ardupilotmega")
    yield
    monkeypatch.undo()  # the environment as it was, then the dialect that goes with it
    mavutil.set_dialect("ardupilotmega")


def client(address: tuple[str, int], key: bytes | None) -> mavutil.mavfile:
    conn = mavutil.mavlink_connection(f"udpout:{address[0]}:{address[1]}", source_system=255,
                                      source_component=190, dialect="ardupilotmega")
    if key is not None:
        conn.setup_signing(key, sign_outgoing=True)
    return conn


def param_set(name: str, value: float) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_param_set_message(1, 1, name.encode(), value,
                                             mavlink.MAV_PARAM_TYPE_REAL32)


def answered(conn: mavutil.mavfile, seconds: float = 1.5) -> mavlink.MAVLink_message | None:
    """The vehicle's COMMAND_ACK to a REQUEST_MESSAGE, if any came."""
    conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                               mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    return conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=seconds)


def settle() -> None:
    time.sleep(0.3)


def test_only_the_right_key_commands_a_signing_vehicle() -> None:
    with Swarm(config(signing_key=KEY)) as swarm:
        vehicle, address = swarm.vehicles[0], swarm.addresses[0]
        good, bare, wrong = client(address, KEY), client(address, None), client(address, OTHER)
        try:
            ack = answered(good)
            assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
            assert ack.get_signed() and good.mav.signing.goodsig_count > 0
            assert answered(bare) is None and answered(wrong) is None
            for conn in (bare, wrong):
                conn.mav.send(param_set("RTL_ALT", 7700.0))
            settle()
            assert vehicle.model.params["RTL_ALT"] == 1500.0
            # MAVLink 1 has no signature at all: refused too.
            legacy = mavlink.MAVLink(None, 255, 190)
            legacy.WIRE_PROTOCOL_VERSION = "1.0"
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as v1:
                v1.sendto(param_set("RTL_ALT", 6600.0).pack(legacy, force_mavlink1=True),
                          address)
            settle()
            assert vehicle.model.params["RTL_ALT"] == 1500.0
            good.mav.send(param_set("RTL_ALT", 5500.0))
            settle()
            assert vehicle.model.params["RTL_ALT"] == 5500.0
            assert vehicle.signing is not None and vehicle.signing.dropped >= 5
        finally:
            for conn in (good, bare, wrong):
                conn.close()


def test_a_replayed_frame_is_dropped_even_from_another_socket() -> None:
    with Swarm(config(signing_key=KEY)) as swarm, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as replayer:
        vehicle, address = swarm.vehicles[0], swarm.addresses[0]
        good = client(address, KEY)
        try:
            old = param_set("RTL_ALT", 4000.0).pack(good.mav)
            good.write(old)
            settle()
            assert vehicle.model.params["RTL_ALT"] == 4000.0
            good.mav.send(param_set("RTL_ALT", 6000.0))
            settle()
            before = vehicle.signing.dropped if vehicle.signing else 0
            replayer.sendto(old, address)  # same link id, system and component, older stamp
            good.write(old)
            settle()
            assert vehicle.model.params["RTL_ALT"] == 6000.0
            assert vehicle.signing is not None and vehicle.signing.dropped == before + 2
            # A forged frame claiming the stream's far future does not lock the stream out
            # (pymavlink's own check records the timestamp before it checks the signature).
            forged = bytearray(param_set("RTL_ALT", 9900.0).pack(good.mav))
            forged[-12:-6] = (now_stamp() + 10**9).to_bytes(6, "little")
            replayer.sendto(bytes(forged), address)
            good.mav.send(param_set("RTL_ALT", 7000.0))
            settle()
            assert vehicle.model.params["RTL_ALT"] == 7000.0
        finally:
            good.close()


def test_setup_signing_is_taken_from_a_signed_link_only() -> None:
    with Swarm(config(signing_key=KEY)) as swarm:
        address = swarm.addresses[0]
        old, new = client(address, KEY), client(address, OTHER)
        try:
            old.mav.setup_signing_send(1, 1, OTHER, now_stamp())
            settle()
            assert answered(old) is None
            ack = answered(new)
            assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
        finally:
            old.close()
            new.close()
    with Swarm(config()) as swarm:  # no key: nobody may set one over the air
        bare = client(swarm.addresses[0], None)
        try:
            bare.mav.setup_signing_send(1, 1, KEY, now_stamp())
            settle()
            assert swarm.vehicles[0].signing is None
            assert answered(bare) is not None
        finally:
            bare.close()


def test_the_key_file_is_64_hex_digits_readable_by_its_owner(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "mavlink.key"
    path.write_text(KEY.hex() + "\n")
    path.chmod(0o600)
    assert load_signing_key(path) == KEY
    assert now_stamp(EPOCH_2015 + 1.5) == 150_000
    path.write_text("abc\n")
    assert main(["sim", "--signing-key", str(path)]) == 2
    assert "expected 64 hex digits" in capsys.readouterr().err
