"""Compute nodes run real model slices on real tensors sent over zenoh between processes."""

from __future__ import annotations

import queue
import subprocess
import sys
import threading
import time

import pytest
import torch
import zenoh

from policies.env.assignment import Assignment
from policies.models import build_model
from swarmctl.dnn.submit import Submitter
from vehicles_sim.bus import keys
from vehicles_sim.bus.assignment import AssignmentMsg, encode_assignment
from vehicles_sim.bus.codec import TensorFrame, decode_tensors, encode_tensors
from vehicles_sim.bus.config import free_tcp_endpoint, peer_config
from vehicles_sim.bus.liveliness import VehicleWatcher
from vehicles_sim.bus.session import declare_subscriber, open_session
from vehicles_sim.compute.compute_node import ComputeNode

RUN = "compute-test"
pytestmark = pytest.mark.filterwarnings("ignore:The given buffer is not writable")


@pytest.fixture(scope="module")
def yolo() -> torch.nn.Module:
    return build_model("yolov5s", 64, seed=0)


def _task(task: str, uavs: tuple[int, ...], cuts: tuple[int, ...]) -> AssignmentMsg:
    return AssignmentMsg.of(Assignment(uavs, cuts), run=RUN, task=task, model="yolov5s",
                            deadline_s=5.0, issued_at=0.0, policy_version=1)


def _results(session: zenoh.Session) -> tuple[queue.Queue[TensorFrame], zenoh.Subscriber]:
    got: queue.Queue[TensorFrame] = queue.Queue()
    sub = declare_subscriber(session, keys.result(RUN, 0),
                             lambda s: got.put(decode_tensors(s.payload.to_bytes())))
    return got, sub


def test_frame_that_arrives_before_its_assignment_waits_for_it(yolo) -> None:
    session = open_session(peer_config(free_tcp_endpoint()))
    node = ComputeNode(session, RUN, 1, {"yolov5s": yolo})
    try:
        got, _sub = _results(session)
        x = torch.randn(1, 3, 64, 64, generator=torch.Generator().manual_seed(1))
        msg = _task("early", (1,), (25,))
        session.put(keys.tensor(RUN, 1), encode_tensors(TensorFrame("early", 0, "0",
                                                                    {"input": x})))
        session.put(keys.assign(RUN, 1), encode_assignment(msg))
        frame = got.get(timeout=10)
        assert (frame.task, frame.stage, frame.cut) == ("early", 1, "25")
        assert torch.equal(yolo.output(dict(frame.tensors)), yolo(x))
        assert [(r.task, r.blocks) for r in node.records] == [("early", (0, 25))]
    finally:
        node.close()
        session.close()


class _SlowModel:
    """A stage that takes 0.2 s, counting the stages run."""

    def __init__(self) -> None:
        self.started = threading.Event()
        self.runs = 0

    def run(self, start: int, stop: int, state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        self.started.set()
        time.sleep(0.2)
        self.runs += 1
        return {"x": torch.zeros(1)}


def test_close_drops_the_queued_stages_and_waits_for_the_running_one() -> None:
    """A process must not exit while its worker runs torch: the exit-time C++ destructors
    meet the running thread and abort the process (exit 134). Close used to wait 5 s for a
    worker whose stop came behind every queued stage, then let the process exit anyway."""
    session = open_session(peer_config(free_tcp_endpoint()))
    model = _SlowModel()
    node = ComputeNode(session, RUN, 1, {"yolov5s": model})  # type: ignore[dict-item]
    _got, _sub = _results(session)
    try:
        for i in range(40):  # 8 s of queued work
            session.put(keys.assign(RUN, 1), encode_assignment(_task(f"q{i}", (1,), (25,))))
            session.put(keys.tensor(RUN, 1), encode_tensors(
                TensorFrame(f"q{i}", 0, "0", {"input": torch.zeros(1)})))
        assert model.started.wait(10)
    finally:
        began = time.monotonic()
        node.close()
        closing_s = time.monotonic() - began
    ran = model.runs
    time.sleep(0.5)
    session.close()
    assert closing_s < 2.0
    assert model.runs == ran < 40  # nothing ran after close returned


@pytest.mark.slow
def test_yolov5s_split_over_two_follower_processes_matches_one_process(
    request: pytest.FixtureRequest,
) -> None:
    listen = free_tcp_endpoint()
    leader = open_session(peer_config(listen))
    procs = [subprocess.Popen(
        [sys.executable, "-m", "vehicles_sim.compute", "--run", RUN, "--vehicle", str(v),
         "--listen", free_tcp_endpoint(), "--connect", listen, "--model", "yolov5s:64:0"],
        stdout=subprocess.PIPE, text=True) for v in (1, 2)]
    try:
        yolo = request.getfixturevalue("yolo")  # built while the followers build theirs
        for proc in procs:
            assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        watcher = VehicleWatcher(leader, RUN)
        assert watcher.wait_for(lambda alive: alive == {1, 2}, timeout=10)
        got, _sub = _results(leader)
        x = torch.randn(1, 3, 64, 64, generator=torch.Generator().manual_seed(2))
        submitter = Submitter(leader)
        frame = None
        for attempt in range(20):  # subscriptions reach the leader a moment after the tokens
            submitter.submit(_task(f"t{attempt}", (1, 2), (10, 25)), yolo.initial_state(x))
            try:
                frame = got.get(timeout=2)
                break
            except queue.Empty:
                continue
        assert frame is not None, "no result from the pipeline"
        assert (frame.stage, frame.cut) == (2, "25")  # both stages ran, in order
        torch.testing.assert_close(yolo.output(dict(frame.tensors)), yolo(x), rtol=1e-5,
                                   atol=1e-5)
        watcher.close()
    finally:
        for proc in procs:
            proc.kill()
            proc.wait(5)
            assert proc.stdout is not None
            proc.stdout.close()
        leader.close()
