"""Failover across real vehicle processes: a follower SIGKILLed mid-run costs no task."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

import pytest

from swarmctl.dnn.setup import BusOptions, DnnRun
from swarmctl.flight.processes import FleetLayout, VehicleProcesses
from swarmctl.planner.routes import plan
from tests.dnn_helpers import demo_mission, reached

pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings("ignore:The given buffer")]


def _layout(dnn: DnnRun, n: int) -> FleetLayout:
    return FleetLayout(run=dnn.spec.run, vehicles=n, home=(47.397742, 8.545594, 488.0),
                       spacing_m=5.0, speedup=50.0, hub=dnn.hub,
                       credentials=dnn.credentials.path)


def test_killed_follower_is_noticed_and_its_tasks_rerun_elsewhere(tmp_path: Path) -> None:
    mission = demo_mission().model_copy(
        update={"bus": demo_mission().bus.model_copy(update={"tasks_per_target": 6})})
    opts = BusOptions(policy="best-single", processes=True)
    with DnnRun(mission, plan(mission), opts, tmp_path) as dnn, \
            VehicleProcesses(_layout(dnn, mission.swarm.vehicles)) as procs:
        stage = dnn.stage
        assert stage is not None
        killed: dict[str, float] = {}

        async def scenario() -> None:
            await stage.wait_ready()
            job = asyncio.create_task(stage.on_target(reached(mission, "T2")))
            await asyncio.sleep(0.05)  # every task of the target is dispatched
            busy = [u for r in stage.runs if r.latency_wall_s is None for u in r.ran.uavs]
            victim = busy[-1]  # a follower (best-single never uses the leader)
            killed["at"], killed["vehicle"] = time.time(), victim
            procs.kill(victim)
            await job

        asyncio.run(scenario())
        victim = int(killed["vehicle"])
        summary = stage.summary()
        left = [e for e in summary["vehicle_events"] if e["event"] == "left"]
        assert [e["vehicle"] for e in left] == [victim]
        assert left[0]["at"] - killed["at"] < 1.0
        assert summary["lost"] == 0 and summary["completed"] == summary["tasks"] == 6, \
            summary["lost_tasks"]
        assert summary["reassigned"] >= 1
        rerun = [r for r in summary["per_task"] if r["reassigned"]]
        assert all(victim not in r["ran"]["uavs"] for r in rerun)

        procs.restart(victim)
        asyncio.run(stage.wait_ready())
        asyncio.run(stage.on_target(reached(mission, "T3")))
        summary = stage.summary()
    assert [e["event"] for e in summary["vehicle_events"]] == ["left", "rejoined"]
    assert summary["completed"] == summary["tasks"] == 12 and summary["lost"] == 0, \
        summary["lost_tasks"]
