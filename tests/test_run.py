"""`swarmctl run` as a user runs it: a real process, files on disk, Ctrl-C, bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from swarmctl.mission.flight_energy import DEFAULT_BATTERY_WH
from tests.conftest import free_udp_port, free_udp_port_block
from tests.mission_texts import two_vehicles

SWARMCTL = [sys.executable, "-m", "swarmctl"]
MISSION = two_vehicles("cli-small")


def _run(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*SWARMCTL, *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def mission_file(tmp_path: Path) -> Path:
    path = tmp_path / "small.yaml"
    path.write_text(MISSION)
    return path


@pytest.mark.slow
def test_run_writes_report_tlog_and_plot(mission_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    done = _run("run", str(mission_file), "--speedup", "200", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert "2/2 vehicles completed, 2/2 targets reached" in done.stdout
    report = json.loads((out / "report.json").read_text())
    assert report["mission"] == "cli-small" and report["speedup"] == 200.0
    assert set(report["vehicles"]) == {"1", "2"}
    for row in report["vehicles"].values():
        assert {"items_uploaded", "items_reached", "distance_m", "energy_j", "battery_end_pct",
                "failsafe"} <= set(row)
        assert row["status"] == "completed" and row["failsafe"] is None
    assert [t["id"] for t in report["targets"]] == report["route"]
    assert all(t["reached_s"] > 0 for t in report["targets"])
    assert report["flown_distance_m"] == pytest.approx(report["planned_distance_m"], rel=0.01)
    # The plan's energy estimate is what the simulated battery paid (issue 17, case 10).
    planned = json.loads((out / "plan.json").read_text())["flight_energy"]
    assert planned["feasible"] and planned["battery_wh"] == DEFAULT_BATTERY_WH  # the sim's
    assert planned["energy_wh"] == pytest.approx(report["vehicles"]["1"]["energy_j"] / 3600,
                                                 rel=0.05)
    assert (out / "flight.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "mission.plan").exists()
    log = mavutil.mavlink_connection(str(out / "flight.tlog"))
    sysids = set()
    while (msg := log.recv_match(type="HEARTBEAT")) is not None:
        sysids.add(msg.get_srcSystem())
    assert sysids == {1, 2}


@pytest.mark.slow
def test_ctrl_c_sends_everyone_home_and_still_writes_the_report(mission_file: Path,
                                                               tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.Popen([*SWARMCTL, "run", str(mission_file), "--speedup", "5", "--out",
                             str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env={**os.environ, "COLUMNS": "200"})
    assert proc.stdout is not None
    for line in proc.stdout:
        if "started 2 vehicles" in line:
            break
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=90)
    assert proc.returncode == 130, stderr
    report = json.loads((out / "report.json").read_text())
    assert report["interrupted"] is True
    assert report["outcome"]["result"] == "interrupted" and report["outcome"]["exit_code"] == 130
    for row in report["vehicles"].values():
        assert row["status"] == "interrupted"
        assert row["reason"].endswith("landed")
        assert row["flight_time_s"] is not None
    assert "interrupted: returning 2 vehicles to launch" in stdout


def armed_heartbeats(tlog: Path) -> int:
    log, armed = mavutil.mavlink_connection(str(tlog)), 0
    while (msg := log.recv_match(type="HEARTBEAT")) is not None:
        armed += bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    return armed


@pytest.mark.slow
def test_a_battery_short_of_the_flight_is_refused_and_forced_it_fails(mission_file: Path,
                                                                      tmp_path: Path) -> None:
    out = tmp_path / "out"
    refused = _run("run", str(mission_file), "--speedup", "200", "--out", str(out),
                   "--battery-wh", "1", "--no-dnn")
    assert refused.returncode == 3, refused.stderr
    report = json.loads((out / "report.json").read_text())
    assert report["outcome"]["result"] == "preflight_refused"
    assert report["preflight"]["passed"] is False and report["preflight"]["forced"] is False
    for sysid, why in report["preflight"]["problems"].items():
        assert why[0].startswith("battery 100 %: the flight needs about"), (sysid, why)
        assert report["vehicles"][sysid]["status"] == "preflight"
    assert armed_heartbeats(out / "flight.tlog") == 0
    assert "preflight refused (exit code 3)" in refused.stdout
    forced = _run("run", str(mission_file), "--speedup", "200", "--out", str(out),
                  "--battery-wh", "1", "--no-dnn", "--force")
    assert forced.returncode == 1, forced.stderr
    report = json.loads((out / "report.json").read_text())
    assert report["preflight"]["forced"] is True
    assert report["outcome"]["result"] == "mission_failed"
    assert {v["status"] for v in report["vehicles"].values()} == {"failsafe"}
    assert "mission failed (exit code 1)" in forced.stdout


@pytest.mark.slow
def test_attached_to_too_few_vehicles_nothing_flies(mission_file: Path, tmp_path: Path) -> None:
    offboard, gcs = free_udp_port_block(2), free_udp_port()
    sim = subprocess.Popen([*SWARMCTL, "sim", "--vehicles", "1", "--speedup", "50",
                            "--offboard-port", str(offboard), "--gcs-port", str(gcs),
                            "--listen-port", str(free_udp_port_block(1))],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    out = tmp_path / "out"
    try:
        done = _run("run", str(mission_file), "--attach", "--speedup", "50", "--out", str(out),
                    "--vehicles-base-port", str(offboard), "--gcs-port", str(gcs), "--no-dnn")
    finally:
        sim.send_signal(signal.SIGTERM)
        sim.communicate(timeout=10)
    assert done.returncode == 3, done.stderr
    report = json.loads((out / "report.json").read_text())
    assert report["outcome"]["reasons"] == ["vehicle 2: preflight (no autopilot heartbeat)"]
    assert report["vehicles"]["1"]["status"] == "preflight"
    assert report["preflight"]["problems"] == {"2": ["no autopilot heartbeat"]}
    assert armed_heartbeats(out / "flight.tlog") == 0


def test_bad_input_is_one_line_and_exit_2(tmp_path: Path) -> None:
    missing = _run("run", str(tmp_path / "nope.yaml"))
    assert missing.returncode == 2
    assert "nope.yaml: cannot read file" in missing.stderr
    assert "Traceback" not in missing.stderr
    bad_speed = _run("run", str(tmp_path / "x.yaml"), "--speedup", "500")
    assert bad_speed.returncode == 2


def test_a_second_run_on_an_out_directory_in_use_is_refused(tmp_path: Path) -> None:
    """Issue 17, case 7: two runs with the same --out both exited 0 and overwrote each
    other's report. The first run holds a lock there; here the test holds it, as a first
    run would, and the run is refused before anything is written."""
    import fcntl

    mission, out = tmp_path / "m.yaml", tmp_path / "out"
    mission.write_text(MISSION)
    out.mkdir()
    with (out / ".swarmctl-run.lock").open("a+") as held:
        held.write("pid 12345\n")
        held.flush()
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        done = _run("run", str(mission), "--out", str(out), "--no-dnn")
    assert done.returncode == 2, done.stderr
    assert "another swarmctl run (pid 12345) is writing there" in " ".join(done.stderr.split())
    assert not (out / "plan.json").exists()


@pytest.mark.slow
def test_run_json_prints_the_report_alone_on_stdout(mission_file: Path, tmp_path: Path) -> None:
    out = tmp_path / ("an-output-directory-with-a-long-name-" * 2)
    done = _run("run", str(mission_file), "--speedup", "200", "--no-dnn", "--out", str(out),
                "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout) == json.loads((out / "report.json").read_text())
    # The summary went to stderr, each line whole though the stream is no terminal.
    assert f"wrote {out}/: report.json, flight.tlog, flight.png and the plan" in done.stderr


@pytest.mark.slow
def test_vehicle_processes_send_to_the_mavlink_host_the_controller_listens_on(
        mission_file: Path, tmp_path: Path) -> None:
    """127.0.0.2 is loopback but not 127.0.0.1: vehicles that sent to 127.0.0.1 regardless
    were never heard (preflight: no autopilot heartbeat, exit 3)."""
    done = _run("run", str(mission_file), "--processes", "--no-dnn", "--speedup", "200",
                "--mavlink-host", "127.0.0.2", "--out", str(tmp_path / "out"), timeout=120)
    assert done.returncode == 0, done.stderr
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert {row["status"] for row in report["vehicles"].values()} == {"completed"}
