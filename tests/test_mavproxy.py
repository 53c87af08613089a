"""MAVProxy as the ground station: load a WPL 110 file, list it back, switch to AUTO."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vehicles_sim.modes import CopterMode
from vehicles_sim.swarm import Swarm, SwarmConfig

MAVPROXY = Path(sys.executable).with_name("mavproxy.py")


def mavproxy(port: int, *commands: str) -> list[str]:
    """MAVProxy connecting out to the vehicle listening on `port`, with no console."""
    return [str(MAVPROXY), f"--master=udpout:127.0.0.1:{port}", "--target-system=1",
            "--target-component=1", "--no-state", "--non-interactive",
            *(("--cmd=" + "; ".join(commands),) if commands else ())]

WPL = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.000000\t1
1\t0\t3\t22\t0\t0\t0\t0\t0.000000\t0.000000\t20.000000\t1
2\t0\t3\t16\t2.000000\t0\t0\t0\t47.398742\t8.545594\t25.000000\t1
3\t0\t3\t16\t0\t0\t0\t0\t47.398742\t8.547123\t25.000000\t1
4\t0\t3\t19\t5.000000\t0\t0\t0\t47.397123\t8.547123\t30.000000\t1
5\t0\t3\t20\t0\t0\t0\t0\t0.000000\t0.000000\t0.000000\t1
"""


def rows(text: str) -> list[list[float]]:
    return [[float(field) for field in line.split("\t")] for line in text.splitlines()[1:]]


@pytest.mark.slow
def test_mavproxy_loads_lists_and_flies_auto(tmp_path):
    (tmp_path / "in.txt").write_text(WPL)
    config = SwarmConfig(vehicles=1, listen_base_port=0, offboard_base_port=None,
                         gcs_port=None)
    with Swarm(config) as swarm:
        port = swarm.addresses[0][1]
        # MAVProxy's --cmd runs before the first heartbeat: the vehicle listens and MAVProxy
        # connects out (udpout), so the upload is not lost; `repeat` spaces the later steps.
        # MAVProxy never exits by itself: wait (bounded) for the saved list and AUTO, then stop
        # it, so a slow start on a loaded machine is not mistaken for a failure.
        proc = subprocess.Popen(
            mavproxy(port, "wp load in.txt", "repeat add 1 wp list",
                     "repeat add 2 wp save out.txt", "repeat add 2 mode auto"),
            cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        model = swarm.vehicles[0].model
        out = tmp_path / "out.txt"
        try:
            deadline = time.monotonic() + 45.0
            while time.monotonic() < deadline and not (
                model.mode == CopterMode.AUTO and out.exists()
                and len(out.read_text().splitlines()) == len(WPL.splitlines())
            ):
                time.sleep(0.2)
        finally:
            proc.terminate()
            proc.wait(timeout=10)
        stored = [(item.command, item.lat, item.lon, item.z) for item in model.mission]
        mode = model.mode
    sent, listed = rows(WPL), rows((tmp_path / "out.txt").read_text())
    assert len(listed) == len(sent) == len(stored)
    for want, got, kept in zip(sent, listed, stored, strict=True):
        assert got[:8] == want[:8] and got[11] == want[11]
        assert got[8:10] == pytest.approx(want[8:10], abs=1e-6)
        assert got[10] == pytest.approx(want[10], abs=1e-3)
        assert kept[0] == want[3] and kept[1:3] == pytest.approx(want[8:10], abs=1e-7)
    assert mode == CopterMode.AUTO


def mavproxy_fence_lines(fence_enable: float, seconds: float) -> list[str]:
    """MAVProxy's own words about the fence of a vehicle with FENCE_ENABLE set."""
    config = SwarmConfig(vehicles=1, listen_base_port=0, offboard_base_port=None,
                         gcs_port=None, params={"FENCE_ENABLE": fence_enable})
    with Swarm(config) as swarm:
        proc = subprocess.Popen(
            mavproxy(swarm.addresses[0][1]), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True)
        time.sleep(seconds)
        proc.terminate()
        out, _ = proc.communicate(timeout=10)
    return [line for line in out.splitlines() if line.startswith("fence ")]


def test_mavproxy_sees_a_fence_only_when_one_is_on():
    """SYS_STATUS used to flag a geofence present and enabled with the fence off, and
    MAVProxy printed "fence enabled" for a vehicle with no fence. As on ArduCopter the
    default FENCE_TYPE's fences are present; enabled only with FENCE_ENABLE."""
    assert mavproxy_fence_lines(0.0, 5.0) == ["fence present"]
    assert mavproxy_fence_lines(1.0, 5.0) == ["fence present", "fence enabled"]


def test_a_swarmctl_plan_file_flown_from_mavproxy_cruises_at_the_missions_speed(tmp_path):
    """`swarmctl plan` used to write the files without the DO_CHANGE_SPEED item `run`
    uploads: flown from MAVProxy, the vehicle kept its 10 m/s default instead of 20."""
    from swarmctl.cli import main
    from swarmctl.mission.files import load_mission

    mission_file = Path(__file__).resolve().parents[1] / "missions" / "demo.yaml"
    assert main(["plan", str(mission_file), "--out", str(tmp_path)]) == 0
    speed = load_mission(mission_file).speed_mps
    config = SwarmConfig(vehicles=1, speedup=20.0, listen_base_port=0,
                         offboard_base_port=None, gcs_port=None)
    with Swarm(config) as swarm:
        model = swarm.vehicles[0].model
        assert model.params.si("WPNAV_SPEED") < speed
        proc = subprocess.Popen(
            # As with ArduCopter: arm outside AUTO, then AUTO and MISSION_START (MAVProxy's
            # `long`), since an AUTO copter on the ground waits for a throttle it has not.
            mavproxy(swarm.addresses[0][1], "wp load mission.waypoints",
                     "repeat add 2 mode guided", "repeat add 2 arm throttle",
                     "repeat add 2 mode auto", "repeat add 2 long MISSION_START"),
            cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        fastest = 0.0
        try:
            deadline = time.monotonic() + 45.0
            while time.monotonic() < deadline and fastest < speed - 0.01:
                fastest = max(fastest, math.hypot(*model.velocity[:2]))
                time.sleep(0.05)
        finally:
            proc.terminate()
            proc.wait(timeout=10)
    assert fastest == pytest.approx(speed)
