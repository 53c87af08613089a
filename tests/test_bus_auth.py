"""The bus against a hostile peer (issue 17, case 4): without the run's credentials a process
on the machine links to no session of the run; with them, a member's forged results are
ignored and its unassigned tensors cannot pile up. Real zenoh sessions on loopback."""

from __future__ import annotations

import asyncio
import queue
import time
from pathlib import Path

import pytest
import torch
import zenoh

from policies.env.assignment import LEADER, Assignment
from policies.models import build_model
from swarmctl.dnn.setup import BusOptions, DnnRun
from swarmctl.planner.routes import plan
from tests.dnn_helpers import demo_mission, reached
from vehicles_sim.bus import keys
from vehicles_sim.bus.assignment import AssignmentMsg, decode_assignment, encode_assignment
from vehicles_sim.bus.auth import CREDENTIALS_FILE, BusCredentials
from vehicles_sim.bus.codec import StageTrace, TensorFrame, decode_tensors, encode_tensors
from vehicles_sim.bus.config import free_tcp_endpoint, peer_config
from vehicles_sim.bus.session import declare_subscriber, open_session
from vehicles_sim.compute import compute_node

pytestmark = pytest.mark.filterwarnings("ignore:The given buffer is not writable")


def _heard(sessions: dict[str, zenoh.Session]) -> dict[str, set[str]]:
    """Who hears whom: every session subscribes, then each puts its own name."""
    got: dict[str, set[str]] = {name: set() for name in sessions}
    subs = [s.declare_subscriber("auth-test/**", lambda sample, n=name: got[n].add(
        sample.payload.to_bytes().decode())) for name, s in sessions.items()]
    time.sleep(1.5)  # links and subscriptions propagate
    for name, s in sessions.items():
        s.put("auth-test/x", name.encode())
    time.sleep(1.0)
    for sub in subs:
        sub.undeclare()
    return got


def test_late_members_link_to_every_member_with_credentials(tmp_path: Path) -> None:
    """A peer that joins a running, authenticated swarm (`swarmctl policy push`, a restarted
    vehicle) is linked by gossip to every member. With both sides opening at once, 1 in 6
    joiners used to miss a vehicle for good, so 20 in a row would almost never pass."""
    creds = BusCredentials.generate(tmp_path)
    hub = free_tcp_endpoint()
    members = [open_session(peer_config(hub, auth=creds))]
    members += [open_session(peer_config(free_tcp_endpoint(), [hub], auth=creds))
                for _ in range(4)]
    queryables = [s.declare_queryable(f"auth-test/{i}", lambda q, i=i: q.reply(
        f"auth-test/{i}", b"here")) for i, s in enumerate(members[1:])]
    try:
        for _ in range(20):
            joiner = open_session(peer_config(free_tcp_endpoint(), [hub], auth=creds))
            found: set[str] = set()
            deadline = time.monotonic() + 3.0
            while len(found) < 4 and time.monotonic() < deadline:
                found |= {str(r.ok.key_expr) for r in joiner.get("auth-test/*", timeout=0.5)
                          if r.ok is not None}
            joiner.close()
            assert found == {f"auth-test/{i}" for i in range(4)}
    finally:
        for q in queryables:
            q.undeclare()
        for s in members:
            s.close()


def test_only_sessions_with_the_runs_credentials_link(tmp_path: Path) -> None:
    creds = BusCredentials.generate(tmp_path)
    assert creds.path.name == CREDENTIALS_FILE and creds.path.stat().st_mode & 0o777 == 0o600
    assert BusCredentials.load(creds.path) == creds
    hub = free_tcp_endpoint()
    wrong = BusCredentials(creds.user, "not-the-password", creds.path)
    sessions = {"hub": open_session(peer_config(hub, auth=creds)),
                "member": open_session(peer_config(free_tcp_endpoint(), [hub], auth=creds)),
                "outsider": open_session(peer_config(free_tcp_endpoint(), [hub])),
                "guesser": open_session(peer_config(free_tcp_endpoint(), [hub], auth=wrong))}
    try:
        heard = _heard(sessions)
    finally:
        for s in sessions.values():
            s.close()
    assert heard == {"hub": {"hub", "member"}, "member": {"hub", "member"},
                     "outsider": {"outsider"}, "guesser": {"guesser"}}


def test_credentials_files_are_refused_unless_private_and_well_formed(tmp_path: Path) -> None:
    path = tmp_path / "c"
    for text, mode, match in (("u:p\n", 0o644, "readable by others"), ("u:p\nv:q\n", 0o600,
                              "one user:password line"), ("no-colon\n", 0o600, "one user")):
        path.write_text(text)
        path.chmod(mode)
        with pytest.raises(ValueError, match=match):
            BusCredentials.load(path)


def _forge(session: zenoh.Session, run: str, sent: list[str]) -> zenoh.Subscriber:
    """For every assignment seen, two results the pipeline did not produce: one at a
    bogus cut, one at the right cut with no trace of the stages."""
    out = session.declare_publisher(keys.result(run, LEADER))

    def on_assign(sample: zenoh.Sample) -> None:
        msg = decode_assignment(sample.payload.to_bytes())
        if msg.task in sent:
            return
        sent.append(msg.task)
        final = msg.split_points[-1]
        for stage, cut, trace in ((len(msg.uavs), "1", ()),
                                  (len(msg.uavs), str(final), ()),
                                  (len(msg.uavs), str(final),
                                   tuple(StageTrace(9, 0, 0, 0, 0) for _ in msg.uavs))):
            out.put(encode_tensors(TensorFrame(msg.task, stage, cut, {"y": torch.ones(2)},
                                               trace)))

    return session.declare_subscriber(f"swarm/{run}/vehicle/*/assign", on_assign)


def test_an_outsider_hears_nothing_and_a_members_forged_results_are_ignored(
        tmp_path: Path) -> None:
    """Case 4: three forged results were reported completed, three at a bogus cut made
    real tasks lost. Now an outsider reaches nothing, and a member's forgeries are counted
    and dropped while the real results complete every task."""
    mission = demo_mission()
    with DnnRun(mission, plan(mission), BusOptions(policy="best-single"), tmp_path) as dnn:
        stage = dnn.stage
        assert stage is not None and dnn.credentials is not None
        outsider = open_session(peer_config(free_tcp_endpoint(), [dnn.hub]))
        member = open_session(peer_config(free_tcp_endpoint(), [dnn.hub], auth=dnn.credentials))
        overheard: queue.Queue[str] = queue.Queue()
        spy = outsider.declare_subscriber("swarm/**", lambda s: overheard.put(str(s.key_expr)))
        outsider_forged: list[str] = []
        member_forged: list[str] = []
        forgers = [_forge(outsider, dnn.spec.run, outsider_forged),
                   _forge(member, dnn.spec.run, member_forged)]
        try:
            async def fly() -> None:
                await stage.wait_ready()
                await asyncio.sleep(1.0)  # the member's subscription reaches the leader
                await stage.on_target(reached(mission, "T1"))

            asyncio.run(fly())
            summary = stage.summary()
        finally:
            for sub in (*forgers, spy):
                sub.undeclare()
            outsider.close()
            member.close()
    assert overheard.empty() and outsider_forged == []
    assert summary["lost"] == 0 and summary["completed"] == summary["tasks"] == 2
    assert len(member_forged) == 2 and summary["rejected_results"] >= 2
    assert all(len(r["ran"]["uavs"]) >= 1 for r in summary["per_task"])


def test_frames_nobody_assigned_are_bounded_and_real_tasks_still_run(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Case 4: 300 frames of 1 MB with no assignment grew a vehicle by 299 MB for good."""
    monkeypatch.setattr(compute_node, "MAX_WAITING_BYTES", 2 << 20)
    yolo = build_model("yolov5s", 64, seed=0)
    session = open_session(peer_config(free_tcp_endpoint()))
    node = compute_node.ComputeNode(session, "flood", 1, {"yolov5s": yolo})
    results: queue.Queue[TensorFrame] = queue.Queue()
    sub = declare_subscriber(session, keys.result("flood", LEADER),
                             lambda s: results.put(decode_tensors(s.payload.to_bytes())))
    try:
        junk = torch.zeros(64 * 1024)  # 256 KiB a frame
        for i in range(100):
            session.put(keys.tensor("flood", 1), encode_tensors(
                TensorFrame(f"junk-{i}", 0, "0", {"input": junk})))
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and len(node._early) < 8:
            time.sleep(0.05)
        time.sleep(0.5)
        assert 0 < node.waiting_bytes() <= 2 << 20
        assert len(node._early) <= compute_node.MAX_FRAMES_WAITING
        msg = AssignmentMsg.of(Assignment((1,), (25,)), run="flood", task="real",
                               model="yolov5s", deadline_s=5.0, issued_at=0.0, policy_version=1)
        session.put(keys.assign("flood", 1), encode_assignment(msg))
        x = torch.randn(1, 3, 64, 64, generator=torch.Generator().manual_seed(4))
        session.put(keys.tensor("flood", 1), encode_tensors(TensorFrame("real", 0, "0",
                                                                        {"input": x})))
        frame = results.get(timeout=10)
        assert (frame.task, frame.cut) == ("real", "25")
    finally:
        sub.undeclare()
        node.close()
        session.close()
