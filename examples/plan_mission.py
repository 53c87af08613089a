"""Plan a mission file with the Python API and print the visit order.

    .venv/bin/python examples/plan_mission.py [missions/demo.yaml]

The same planner `swarmctl plan` runs (the mission's `planner` block: Algorithm 1 by
default), beside the plain greedy tour it is measured against.
"""

from __future__ import annotations

import sys
from pathlib import Path

from swarmctl.mission.files import load_mission
from swarmctl.planner.routes import plan


def main(mission_file: Path) -> None:
    mission = load_mission(mission_file)
    route = plan(mission)
    greedy = plan(mission, "greedy")
    print(f"{mission.name}: {len(route.stops)} targets, planner {route.method}")
    print("order:", " -> ".join(["origin", *route.sequence, "origin"]))
    for i, stop in enumerate(route.stops, start=1):
        print(f"  {i:3d}. {stop.id:>6}  {stop.task_gb:5.1f} GB  hover {stop.hover_s:6.1f} s")
    print(f"F = {route.cost:,.1f} ({greedy.cost:,.1f} greedy), "
          f"distance {route.distance_m / 1000:.3f} km")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "missions/demo.yaml"))
