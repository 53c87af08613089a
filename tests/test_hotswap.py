"""Hot-swap into a running swarm over zenoh: a good push is swapped and acked by every
vehicle and decides the next tasks; a tampered one is refused and the old one decides on."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from swarmctl.cli import app
from swarmctl.dnn.policy_push import Pusher, checkpoint_weights, discover
from swarmctl.dnn.setup import BusOptions, DnnRun
from swarmctl.planner.routes import plan
from swarmctl.view.snapshot import RunState, snapshot
from tests.dnn_helpers import demo_mission, reached, write_checkpoint
from tests.test_view_snapshot import _record
from vehicles_sim.bus.config import free_tcp_endpoint, peer_config
from vehicles_sim.bus.policy_msg import PolicyHeader, sign
from vehicles_sim.bus.session import open_session

pytestmark = pytest.mark.filterwarnings("ignore:The given buffer is not writable")
KEY = b"hot-swap test key 0123456789"


def test_good_push_swaps_and_tampered_push_is_refused(tmp_path: Path) -> None:
    key_file = tmp_path / "policy.key"
    key_file.write_bytes(KEY + b"\n")
    key_file.chmod(0o600)
    mission = demo_mission()
    with DnnRun(mission, plan(mission), BusOptions(policy_key=key_file), tmp_path) as dnn:
        stage = dnn.stage
        assert stage is not None
        obs, act = dnn.spec.shapes

        async def fly(target: str) -> None:
            await stage.wait_ready()
            await stage.on_target(reached(mission, target))

        asyncio.run(fly("T1"))
        ckpt = write_checkpoint(tmp_path / "ckpt", mission.swarm.vehicles, obs[0], act[0])
        runner = CliRunner()
        pushed = runner.invoke(app, ["policy", "push", str(ckpt), "--key", str(key_file),
                                     "--bus-file", str(tmp_path / "bus.json"), "--json"])
        assert pushed.exit_code == 0, pushed.output
        acks = json.loads(pushed.output.splitlines()[-1])
        assert acks == {str(v): {"running": 1, "pushed": 1, "reason": None} for v in range(4)}
        asyncio.run(fly("T2"))

        weights, arch, _, _ = checkpoint_weights(ckpt)
        good = sign(PolicyHeader(2, arch, obs, act), weights, KEY)
        tampered = good[:-100] + bytes([good[-100] ^ 1]) + good[-99:]
        session = open_session(peer_config(free_tcp_endpoint(), [dnn.hub], auth=dnn.credentials))
        # As `swarmctl policy push` does: wait until every vehicle answers the new peer, then
        # push (and resend: a put can still go out before a subscription has reached it).
        assert set(discover(session, dnn.spec.run, 4, timeout_s=10.0)) == set(range(4))
        pusher = Pusher(session, dnn.spec.run)
        refused, _ = pusher.push(tampered, set(range(4)), timeout_s=5, resend_s=0.5)
        assert {v: (a.running, a.reason) for v, a in refused.items()} == {
            v: (1, "bad-signature") for v in range(4)}
        # Signed, the right shapes, but an architecture no vehicle builds (issue 17, case 5),
        # or another actor than the weights describe: refused by all, before any swap.
        other = "diffusion" if arch == "mlp" else "mlp"
        for declared, reason in (("not-an-actor", "architecture-mismatch"),
                                 (other, "bad-policy")):
            refused, _ = pusher.push(sign(PolicyHeader(3, declared, obs, act), weights, KEY),
                                     set(range(4)), timeout_s=5, resend_s=0.5)
            assert {v: (a.running, a.reason) for v, a in refused.items()} == {
                v: (1, reason) for v in range(4)}
        pusher.close()
        session.close()
        asyncio.run(fly("T3"))

        status = runner.invoke(app, ["policy", "status", "--bus-file",
                                     str(tmp_path / "bus.json"), "--json"])
        assert status.exit_code == 0, status.output
        assert {v: s["running"] for v, s in json.loads(status.output).items()} == {
            str(v): 1 for v in range(4)}
        summary = stage.summary()
        version = stage.slot.version
    assert summary["policy_versions"] == {"0": 2, "1": 4}
    assert [r["policy_version"] for r in summary["per_task"]] == [0, 0, 1, 1, 1, 1]
    assert summary["completed"] == summary["tasks"] == 6 and summary["lost"] == 0
    # The browser view shows the swap where it happened: the first task version 1 decided.
    doc = snapshot(RunState.of(_record(tmp_path)), summary, now=0.0, policy_version=version)
    assert doc["dnn"]["swaps"] == [{"task": summary["per_task"][2]["task"], "from": 0, "to": 1}]
    assert doc["dnn"]["policy_version"] == 1
    assert [r["policy_version"] for r in doc["dnn"]["rows"]] == [0, 0, 1, 1, 1, 1]


def test_a_vehicle_process_loads_the_policy_builder_before_any_push() -> None:
    """The first push into a fresh vehicle must not import the policy stack: that import
    made the first swap 176-207 ms against 52-75 ms (`swarmctl bench bus --only hotswap`,
    alternating, 9 vehicles)."""
    probe = ("import sys, vehicles_sim.compute.vehicle_compute; "
             "print(' '.join(m for m in ('policies.checkpoint', 'policies.maddpg') "
             "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.split() == ["policies.checkpoint", "policies.maddpg"]


def test_an_any_swarm_policy_swaps_into_a_running_swarm(tmp_path: Path) -> None:
    """A set policy's interface (one token in, one score out) fits a run of any size: it is
    pushed, verified and built by every vehicle, and the leader decides with it."""
    import torch

    from policies.set_actor import SetConfig, SetPolicy, make_scorer, save_set_policy

    key_file = tmp_path / "policy.key"
    key_file.write_bytes(KEY + b"\n")
    key_file.chmod(0o600)
    torch.manual_seed(0)
    save_set_policy(tmp_path / "set", make_scorer(SetConfig(actor="mlp", hidden=16)),
                    SetConfig(actor="mlp", hidden=16), "mlp-set", "tests")
    mission = demo_mission()
    with DnnRun(mission, plan(mission), BusOptions(policy_key=key_file), tmp_path) as dnn:
        stage = dnn.stage
        assert stage is not None

        async def fly(target: str) -> None:
            await stage.wait_ready()
            await stage.on_target(reached(mission, target))

        asyncio.run(fly("T1"))
        pushed = CliRunner().invoke(app, ["policy", "push", str(tmp_path / "set"), "--key",
                                          str(key_file), "--bus-file",
                                          str(tmp_path / "bus.json"), "--json"])
        assert pushed.exit_code == 0, pushed.output
        acks = json.loads(pushed.output.splitlines()[-1])
        assert acks == {str(v): {"running": 1, "pushed": 1, "reason": None} for v in range(4)}
        asyncio.run(fly("T2"))
        assert isinstance(stage.slot.decide(lambda p: p)[0], SetPolicy)
        summary = stage.summary()
    assert summary["policy_versions"] == {"0": 2, "1": 2}
    assert summary["completed"] == summary["tasks"] == 4 and summary["lost"] == 0
