"""`swarmctl run --signing-key` (issue 16, item 3): the controller signs what it sends and
hears only frames signed with the key, attached to signing vehicles or with embedded ones.
A wrong key is refused before anything flies; so is no key against signing vehicles, a
decision of the controller's tested on scripted vehicles (`test_controller_logic.py`)."""

from __future__ import annotations

import asyncio
import json
import os
import socket
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from swarmctl.flight.processes import FleetLayout
from swarmctl.flight.signing_relay import Signer, SigningRelay, Verifier
from tests.conftest import free_udp_port, free_udp_port_block
from tests.test_run import MISSION, _run
from vehicles_sim.signing import SignedParser, SigningState
from vehicles_sim.swarm import Swarm, SwarmConfig

KEY, OTHER = os.urandom(32), os.urandom(32)


def key_file(path: Path, key: bytes) -> Path:
    path.write_text(key.hex() + "\n")
    path.chmod(0o600)
    return path


@pytest.fixture
def mission_file(tmp_path: Path) -> Path:
    path = tmp_path / "small.yaml"
    path.write_text(MISSION)
    return path


@pytest.fixture
def signing_swarm() -> Iterator[tuple[Swarm, int, int]]:
    """Two vehicles that sign with KEY, on free ports: (swarm, offboard base port, gcs port)."""
    base, gcs = free_udp_port_block(2), free_udp_port()
    with Swarm(SwarmConfig(vehicles=2, speedup=200.0, offboard_base_port=base, gcs_port=gcs,
                           listen_base_port=0, signing_key=KEY)) as swarm:
        yield swarm, base, gcs


def attach(mission_file: Path, out: Path, base: int, gcs: int, *key: str
           ) -> tuple[subprocess.CompletedProcess[str], dict]:
    done = _run("run", str(mission_file), "--attach", "--speedup", "200", "--out", str(out),
                "--vehicles-base-port", str(base), "--gcs-port", str(gcs), "--no-dnn", *key)
    return done, json.loads((out / "report.json").read_text())


def dropped(swarm: Swarm) -> list[int]:
    return [v.signing.dropped if v.signing else -1 for v in swarm.vehicles]


@pytest.mark.slow
def test_the_right_key_flies_signing_vehicles_and_none_of_its_frames_is_dropped(
        mission_file: Path, tmp_path: Path, signing_swarm: tuple[Swarm, int, int]) -> None:
    swarm, base, gcs = signing_swarm
    done, report = attach(mission_file, tmp_path / "out", base, gcs,
                          "--signing-key", str(key_file(tmp_path / "k", KEY)))
    assert done.returncode == 0, done.stdout + done.stderr
    assert {v["status"] for v in report["vehicles"].values()} == {"completed"}
    assert report["signing"] == {"signed": True, "dropped": 0}
    assert "MAVLink 2 signed; 0 frames dropped" in done.stdout
    assert dropped(swarm) == [0, 0]


@pytest.mark.slow
def test_a_wrong_key_hears_nothing_and_sends_nothing(
        mission_file: Path, tmp_path: Path, signing_swarm: tuple[Swarm, int, int]) -> None:
    swarm, base, gcs = signing_swarm
    done, report = attach(mission_file, tmp_path / "out", base, gcs,
                          "--signing-key", str(key_file(tmp_path / "k", OTHER)))
    assert done.returncode == 3, done.stdout + done.stderr
    assert report["signing"]["signed"] and report["signing"]["dropped"] > 0
    for sysid, port in (("1", base), ("2", base + 1)):
        problem = report["preflight"]["problems"][sysid]
        assert problem[0] == "no autopilot heartbeat"
        assert f"frames on udp 127.0.0.1:{port} dropped: unsigned, signed with another" \
            in problem[1]
    # The relay sends to a vehicle only once one of its frames passed the check, so the
    # vehicles heard nothing at all from this run: nothing of theirs to drop, nothing flown.
    assert dropped(swarm) == [0, 0]
    assert not any(r.armed or r.mission_state != "NO_MISSION" for r in swarm.reports())


@pytest.mark.slow
def test_embedded_vehicles_get_the_key(mission_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    done = _run("run", str(mission_file), "--speedup", "200", "--out", str(out), "--no-dnn",
                "--signing-key", str(key_file(tmp_path / "k", KEY)))
    assert done.returncode == 0, done.stdout + done.stderr
    assert json.loads((out / "report.json").read_text())["signing"] == {"signed": True,
                                                                        "dropped": 0}


def test_a_bad_key_file_is_one_line_and_exit_2(mission_file: Path, tmp_path: Path) -> None:
    short = tmp_path / "short.key"
    short.write_text("abc\n")
    short.chmod(0o600)
    done = _run("run", str(mission_file), "--out", str(tmp_path / "out"),
                "--signing-key", str(short))
    assert done.returncode == 2
    assert "expected 64 hex digits" in done.stderr and "Traceback" not in done.stderr
    layout = FleetLayout(run="r", vehicles=1, home=(0.0, 0.0, 0.0), spacing_m=5.0, speedup=1.0,
                         hub="tcp/127.0.0.1:1", signing_key=short)
    argv = layout.argv()
    assert argv[argv.index("--signing-key") + 1] == str(short)


def test_the_relay_signs_an_unsigned_frame_keeping_its_header() -> None:
    gcs = mavlink.MAVLink(None, srcSystem=245, srcComponent=190)
    gcs.seq = 201
    sent = mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                1, float("nan"), 0, 0, 0, 0, 0)
    frame = sent.pack(gcs)
    signer = Signer(KEY, floor=lambda: 1000)
    signed = signer.sign(frame)
    again = signer.sign(frame)
    good = SignedParser(SigningState(KEY))
    good.signing.timestamp = 0
    heard = [good.parse_buffer(signed)[0], good.parse_buffer(again)[0]]
    for msg in heard:
        assert msg.get_type() == "COMMAND_LONG" and msg.get_signed()
        assert (msg.get_srcSystem(), msg.get_srcComponent(), msg.get_seq()) == (245, 190, 201)
    payload = frame[10:10 + frame[1]]
    assert signed[10:10 + signed[1]] == payload  # the NaN too, byte for byte
    stamps = [int.from_bytes(bytes(m.get_msgbuf()[-12:-6]), "little") for m in heard]
    assert stamps == [1000, 1001]  # never back, one up per frame, even on a stopped clock
    wrong = SignedParser(SigningState(OTHER))
    assert wrong.parse_buffer(signed)[0].get_type() == "BAD_DATA"
    assert wrong.signing.dropped == 1
    # MAVLink 1 in, signed MAVLink 2 out.
    v1 = mavlink.MAVLink(None, srcSystem=245, srcComponent=190)
    heartbeat = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, 8, 0, 0, 0, 3)
    msg = good.parse_buffer(signer.sign(heartbeat.pack(v1, force_mavlink1=True)))[0]
    assert msg.get_type() == "HEARTBEAT" and msg.get_signed()


def test_the_relay_passes_only_fresh_frames_signed_with_the_key() -> None:
    vehicle = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    vehicle.signing.secret_key, vehicle.signing.sign_outgoing = KEY, True
    vehicle.signing.timestamp = SigningState(KEY).timestamp + 1
    frame = mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3).pack(vehicle)
    forged = bytearray(frame)
    forged[-1] ^= 1
    verifier = Verifier(KEY, "test")
    assert verifier.messages(bytes(forged), ("127.0.0.1", 1)) == []
    [taken] = verifier.messages(frame, ("127.0.0.1", 1))
    assert bytes(taken.get_msgbuf()) == frame  # forwarded as the vehicle signed it
    assert verifier.messages(frame, ("127.0.0.1", 2)) == []  # replayed from another socket
    assert verifier.dropped == 2


async def test_the_relay_carries_only_signed_frames_between_a_vehicle_and_its_terminal() -> None:
    """The relay's sockets, with this test as the vehicle (UDP) and as MAVSDK (the terminal)."""
    port = free_udp_port()
    relay = await SigningRelay.open(KEY, "127.0.0.1", port)
    assert relay.mavsdk_url == f"serial://{relay.terminal}:921600"
    assert os.stat(relay.terminal).st_mode & 0o077 == 0  # nobody else can open it
    terminal = os.open(relay.terminal, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    vehicle.setblocking(False)
    loop = asyncio.get_running_loop()
    try:
        signer = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        signer.signing.secret_key, signer.signing.sign_outgoing = KEY, True
        signer.signing.timestamp = SigningState(KEY).timestamp + 1
        heartbeat = mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3)
        forged = bytearray(heartbeat.pack(signer))
        forged[-1] ^= 1
        good = heartbeat.pack(signer)
        vehicle.sendto(bytes(forged), ("127.0.0.1", port))
        vehicle.sendto(good, ("127.0.0.1", port))
        await asyncio.sleep(0.2)
        assert os.read(terminal, 4096) == good  # the forged one never reached "MAVSDK"
        assert relay.dropped == 1
        # Written by "MAVSDK": signed on the way out (had the terminal echoed the heartbeat
        # back, the relay would have sent that first).
        command = mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        os.write(terminal, command.pack(mavlink.MAVLink(None, 245, 190)))
        data = await asyncio.wait_for(loop.sock_recv(vehicle, 4096), 2.0)
        [msg] = SignedParser(SigningState(KEY)).parse_buffer(data)
        assert msg.get_type() == "COMMAND_LONG" and msg.get_signed()
    finally:
        vehicle.close()
        os.close(terminal)
        relay.close()
