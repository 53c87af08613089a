"""A vehicle's compute node: runs its stage of each assigned task on the tensors it receives.

For task i the leader publishes an `AssignmentMsg` to every UAV of the pipeline and the
input cut to the first one. The UAV at stage k runs blocks (split_points[k-1],
split_points[k]] (Eq. 12) on the real tensors of the cut and sends the tensors crossing its
last cut to the next UAV, or, at the last stage, to the leader's result key. Frames may
arrive before their assignment (assignments travel at a higher priority, but on their own
queue), so they wait for it. The model runs on a worker thread: zenoh's callback threads
only decode and queue. Each stage appends its `StageTrace` to the frame it sends on, so the
result carries every stage's compute wall time to the leader.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass

import zenoh

from policies.env.assignment import LEADER
from policies.models import SplitModel
from vehicles_sim.bus import keys
from vehicles_sim.bus.assignment import AssignmentMsg, decode_assignment
from vehicles_sim.bus.codec import StageTrace, TensorFrame, decode_tensors
from vehicles_sim.bus.keys import Kind
from vehicles_sim.bus.session import declare_publisher, declare_subscriber, wait_matched
from vehicles_sim.bus.shm import ShmTensorEncoder

log = logging.getLogger(__name__)

ROUTE_WAIT_S = 1.0
"""How long a stage's output waits for its next hop's subscription to reach this node (a
freshly restarted vehicle), before it is sent anyway. A next hop that is dead instead is the
leader's to handle: it re-plans the task within a second of the token going."""

Received = tuple[TensorFrame, float, float]
"""A decoded frame with the instants it arrived and was decoded (`time.time()`)."""

FRAME_WAIT_S = 10.0
"""How long a frame waits for its assignment: the leader publishes the assignments first,
so a frame that waits longer was assigned by nobody, and is dropped."""
MAX_FRAMES_WAITING = 64
MAX_WAITING_BYTES = 256 << 20
"""Tensor bytes held waiting for assignments at once, the oldest dropped first: 300 frames
of 1 MB that nobody assigned grew a vehicle by 299 MB, never released."""
ASSIGNMENT_WAIT_S = 120.0
"""How long an assignment waits for its frame: a late stage legitimately waits while the
stages before it work through a target's tasks, but never past the leader's own task
timeout (60 s), after which the task is re-planned under a new id."""
MAX_ASSIGNMENTS_WAITING = 4096
STOP_WAIT_S = 30.0
"""How long `close` waits for the stage in progress (a second or two of torch). Stages still
queued are dropped: a process must not exit while its worker runs torch, or the C++ runtime's
exit-time destructors meet the running thread and abort it (exit 134)."""


@dataclass(frozen=True)
class StageRecord:
    """One stage this node ran: measured wall time, never the modelled one."""

    task: str
    blocks: tuple[int, int]
    compute_wall_s: float


class ComputeNode:
    """Serves `swarm/<run>/vehicle/<id>/{assign,tensor}` with the given models."""

    def __init__(self, session: zenoh.Session, run: str, vehicle: int,
                 models: Mapping[str, SplitModel]):
        self.run, self.vehicle = run, vehicle
        self._session = session
        self._models = models
        self._lock = threading.Lock()
        self._assignments: OrderedDict[str, tuple[AssignmentMsg, float]] = OrderedDict()
        self._early: OrderedDict[str, Received] = OrderedDict()
        self._work: queue.Queue[tuple[AssignmentMsg, Received] | None] = queue.Queue()
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._encoder = ShmTensorEncoder()
        self.records: list[StageRecord] = []
        self._stopping = threading.Event()
        self._worker = threading.Thread(target=self._serve, name=f"compute-{vehicle}",
                                        daemon=True)
        self._worker.start()
        self._subs = [
            declare_subscriber(session, keys.assign(run, vehicle), self._on_assign),
            declare_subscriber(session, keys.tensor(run, vehicle), self._on_tensor),
        ]

    def _on_assign(self, sample: zenoh.Sample) -> None:
        msg = decode_assignment(sample.payload.to_bytes())
        if msg.model not in self._models:
            raise ValueError(f"task {msg.task}: vehicle {self.vehicle} has no model {msg.model}")
        if self.vehicle not in msg.uavs:
            raise ValueError(f"task {msg.task}: vehicle {self.vehicle} is not in {msg.uavs}")
        with self._lock:
            got = self._early.pop(msg.task, None)
            if got is None:
                self._assignments[msg.task] = (msg, time.monotonic())
                self._expire()
        if got is not None:
            self._work.put((msg, got))

    def _on_tensor(self, sample: zenoh.Sample) -> None:
        arrived = time.time()
        frame = decode_tensors(sample.payload.to_bytes())
        got = (frame, arrived, time.time())
        with self._lock:
            waiting = self._assignments.pop(frame.task, None)
            if waiting is None:
                self._early[frame.task] = got
                self._expire()
        if waiting is not None:
            self._work.put((waiting[0], got))

    def _expire(self) -> None:
        """Drop what waited longer than `WAIT_S`, then the oldest beyond the bounds (under
        the lock)."""
        now, wall = time.monotonic(), time.time()
        while self._assignments and (
                len(self._assignments) > MAX_ASSIGNMENTS_WAITING
                or now - next(iter(self._assignments.values()))[1] > ASSIGNMENT_WAIT_S):
            task, _ = self._assignments.popitem(last=False)
            log.warning("vehicle %d: task %s's assignment had no frame; dropped", self.vehicle,
                        task)
        while self._early and (len(self._early) > MAX_FRAMES_WAITING
                               or self.waiting_bytes() > MAX_WAITING_BYTES
                               or wall - next(iter(self._early.values()))[1] > FRAME_WAIT_S):
            task, _ = self._early.popitem(last=False)
            log.warning("vehicle %d: a frame of task %s had no assignment; dropped",
                        self.vehicle, task)

    def waiting_bytes(self) -> int:
        """Tensor bytes of the frames waiting for their assignment."""
        return sum(t.numel() * t.element_size() for frame, _, _ in self._early.values()
                   for t in frame.tensors.values())

    def _serve(self) -> None:
        while (item := self._work.get()) is not None:
            if self._stopping.is_set():
                continue
            try:
                self._run_stage(*item)
            except Exception:
                log.exception("vehicle %d: stage of task %s failed", self.vehicle, item[0].task)

    def _run_stage(self, msg: AssignmentMsg, got: Received) -> None:
        frame, arrived, decoded = got
        start, stop = msg.blocks_of(self.vehicle)
        stage = msg.stage_of(self.vehicle)
        if frame.stage != stage or frame.cut != str(start):
            raise ValueError(f"task {msg.task}: got stage {frame.stage} at cut {frame.cut}, "
                             f"vehicle {self.vehicle} runs stage {stage} from cut {start}")
        began = time.time()
        out = self._models[msg.model].run(start, stop, dict(frame.tensors))
        trace = StageTrace(self.vehicle, arrived, decoded, began, time.time())
        self.records.append(StageRecord(msg.task, (start, stop), trace.compute_s))
        nxt = msg.next_hop(self.vehicle)
        key = keys.tensor(self.run, nxt) if nxt is not None else keys.result(self.run, LEADER)
        kind = Kind.TENSOR if nxt is not None else Kind.RESULT
        if key not in self._publishers:
            self._publishers[key] = declare_publisher(self._session, key, kind)
        if not wait_matched([self._publishers[key]], ROUTE_WAIT_S):
            log.warning("vehicle %d: no subscriber on %s after %g s; task %s's frame may be "
                        "dropped", self.vehicle, key, ROUTE_WAIT_S, msg.task)
        self._publishers[key].put(self._encoder.encode(
            TensorFrame(msg.task, stage + 1, str(stop), out, (*frame.trace, trace))))

    def close(self) -> None:
        """Stop taking work, drop the queued stages, wait for the one in progress."""
        for sub in self._subs:
            sub.undeclare()
        self._stopping.set()
        self._work.put(None)
        self._worker.join(STOP_WAIT_S)
        if self._worker.is_alive():
            log.warning("vehicle %d: a stage still runs after %g s", self.vehicle, STOP_WAIT_S)
