"""A mission through `swarmctl router`: every session a client of it, DNN tasks completing."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import zenoh

from vehicles_sim.bus import keys
from vehicles_sim.bus.auth import BusCredentials
from vehicles_sim.bus.config import client_config, free_tcp_endpoint
from vehicles_sim.bus.session import open_session

pytestmark = pytest.mark.slow

MISSION = """\
name: routed
origin: {lat: 47.397742, lon: 8.545594}
altitude_m: 20
speed_mps: 20
swarm: {vehicles: 3, formation: line, spacing_m: 10}
bus: {tasks_per_target: 2}
targets:
  - {id: A, east_m: 200.0, north_m: 0.0, task_gb: 2.0}
  - {id: B, east_m: 200.0, north_m: 200.0, task_gb: 1.0}
"""


def test_a_processes_run_through_the_router_completes_every_dnn_task(tmp_path: Path) -> None:
    endpoint = free_tcp_endpoint()
    mission, out = tmp_path / "m.yaml", tmp_path / "out"
    mission.write_text(MISSION)
    creds = BusCredentials.generate(tmp_path)
    router = subprocess.Popen([sys.executable, "-m", "swarmctl", "router", "--listen", endpoint,
                               "--credentials", str(creds.path)],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert router.stdout is not None
        assert "listening on " + endpoint in router.stdout.readline()
        # A client of the router sees every vehicle's token: they registered there, since
        # clients have no other way to meet.
        # The run's bus name gets a random suffix (`dnn.session.run_name`), so watch every run.
        # Without the router's credentials a client is not let in at all.
        with pytest.raises(zenoh.ZError, match="Unable to connect"):
            open_session(client_config(endpoint))
        observer = open_session(client_config(endpoint, auth=creds))
        seen: set[tuple[str, int]] = set()

        def joined(sample: zenoh.Sample) -> None:
            if sample.kind == zenoh.SampleKind.PUT:
                seen.add((str(sample.key_expr).split("/")[1], keys.vehicle_of(
                    str(sample.key_expr))))

        watcher = observer.liveliness().declare_subscriber("swarm/*/vehicle/*/alive", joined)
        done = subprocess.run([sys.executable, "-m", "swarmctl", "run", str(mission),
                               "--processes", "--connect", endpoint, "--bus-credentials",
                               str(creds.path), "--speedup", "50", "--out", str(out)],
                              capture_output=True, text=True, timeout=180)
        watcher.undeclare()
        observer.close()
    finally:
        router.terminate()
        router.wait(10)
    assert done.returncode == 0, done.stderr[-2000:]
    bus = json.loads((out / "bus.json").read_text())
    assert bus["run"].startswith("routed-")
    assert bus == {"run": bus["run"], "connect": endpoint, "router": True,
                   "vehicles": [0, 1, 2],
                   "credentials": str(creds.path.resolve())}
    report = json.loads((out / "report.json").read_text())
    assert {v["status"] for v in report["vehicles"].values()} == {"completed"}
    dnn = report["dnn"]
    assert dnn["tasks"] == 4 and dnn["completed"] == 4 and dnn["lost"] == 0
    assert all(r["status"] == "completed" and r["latency_wall_s"] > 0 for r in dnn["per_task"])
    assert any(u != 0 for r in dnn["per_task"] for u in r["ran"]["uavs"])
    assert seen == {(bus["run"], v) for v in (0, 1, 2)}
