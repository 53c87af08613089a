"""Fly the demo mission in this process with the Python API, then read its report.json.

    .venv/bin/python examples/fly_demo.py [OUT_DIR]

Four simulated vehicles start on free loopback ports, each gets its MAVLink mission, they
fly it at speed-up 200 and land; `write_outputs` writes report.json and flight.png as
`swarmctl run --no-dnn` does (the DNN stage is left out to keep this short).
"""

from __future__ import annotations

import asyncio
import json
import sys
import tempfile
from pathlib import Path

from swarmctl.flight.run import RunOptions, execute, write_outputs
from swarmctl.mission.files import load_mission
from swarmctl.planner.routes import plan

SPEEDUP = 200.0


def main(out: Path) -> int:
    mission = load_mission("missions/demo.yaml")
    route = plan(mission)
    record = asyncio.run(execute(mission, route, RunOptions(speedup=SPEEDUP)))
    write_outputs(out, record, SPEEDUP)
    report = json.loads((out / "report.json").read_text())
    for sysid, vehicle in report["vehicles"].items():
        print(f"vehicle {sysid} ({vehicle['role']}): {vehicle['status']}, "
              f"{vehicle['distance_m'] / 1000:.2f} km, battery {vehicle['battery_end_pct']} %")
    reached = [t["id"] for t in report["targets"] if t["reached_s"] is not None]
    print(f"targets reached: {' '.join(reached)}; result {report['outcome']['result']}; "
          f"wrote {out / 'report.json'}")
    return report["outcome"]["exit_code"]


if __name__ == "__main__":
    if len(sys.argv) > 1:
        sys.exit(main(Path(sys.argv[1])))
    with tempfile.TemporaryDirectory() as tmp:
        sys.exit(main(Path(tmp)))
