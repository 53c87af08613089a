"""The leader's DNN stage: at every target, decide each task, run it on the swarm, collect.

Hooked into the controller's per-target event (`TargetReached`). For each task of the data
collected at the target (`tasks.TaskStream`) the leader runs the policy on every
agent's observation, from its `PolicySlot` (so a hot-swap lands between two decisions and
the version behind each is known), publishes the assignment to every UAV of the pipeline
and the input tensor to the first (`Submitter`), and waits for the result on its result
key. A follower whose liveliness token disappears is dead: each pending task that uses it
is re-planned over the live vehicles and sent again from the raw input (the leader holds
the data; the dead follower's tensor is gone). A task is lost only when no follower is
left, and then it is named.

Two clocks, never mixed: `*_model_*` figures are the system model's (Eqs. 9-22, scored by
the env's `execute` in the task's decision state), `*_wall_*` figures are measured on this
machine (publish to result, real torch on real tensors over real zenoh).
"""

from __future__ import annotations

import asyncio
import logging
import statistics
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Literal, TypedDict

import torch
import zenoh

from policies.env import Assignment, Outcome
from policies.env.assignment import LEADER
from policies.policy import Policy
from swarmctl.dnn.submit import Submitter
from swarmctl.dnn.tasks import Task, TaskStream
from swarmctl.flight.controller import TargetReached
from vehicles_sim.bus import keys
from vehicles_sim.bus.assignment import AssignmentMsg
from vehicles_sim.bus.codec import TensorFrame, decode_tensors
from vehicles_sim.bus.keys import Kind
from vehicles_sim.bus.liveliness import VehicleWatcher
from vehicles_sim.bus.policy_msg import PolicySlot
from vehicles_sim.bus.session import declare_publisher, declare_subscriber, wait_matched
from vehicles_sim.compute.vehicle_compute import DnnSpec

Notify = Callable[[str], None]
log = logging.getLogger(__name__)


@dataclass
class TaskRun:
    """One task from decision to result (or loss)."""

    task: Task
    plan: Assignment
    """What the policy asked for (dead agents sat out)."""
    ran: Assignment
    """What was sent on the bus: the plan's feasible prefix, else the best live follower."""
    outcome: Outcome
    """The modelled outcome of `ran` in the task's decision state."""
    policy_version: int
    issued: float
    """time.perf_counter() when the first attempt was published."""
    done: asyncio.Future[None]
    attempt: int = 0
    reassigned: int = 0
    latency_wall_s: float | None = None
    lost_reason: str | None = None

    @property
    def name(self) -> str:
        return f"{self.task.target}/{self.task.index}"

    @property
    def wire_id(self) -> str:
        """The task id on the bus: a re-plan gets a new one, so a late result is ignored."""
        return f"{self.name}#{self.attempt}"


@dataclass
class VehicleEvent:
    vehicle: int
    event: str
    at: float
    """time.time() when the leader noticed it."""


class Pipeline(TypedDict):
    uavs: list[int]
    split_points: list[int]


class TaskRow(TypedDict):
    """One task of the report's `dnn.per_task`."""

    task: str
    target: str
    policy_version: int
    plan: Pipeline
    ran: Pipeline
    reassigned: int
    status: Literal["lost", "completed", "pending"]
    deadline_model_s: float
    aoi_model_s: float
    completed_model: bool
    energy_model_j: float
    utility_model: float
    latency_wall_s: float | None


class LostTask(TypedDict):
    task: str
    reason: str | None


class VehicleEventRow(TypedDict):
    vehicle: int
    event: str
    at: float


class DnnSummary(TypedDict):
    """The report's `dnn` object (docs/dnn-stage.md says what each field measures)."""

    run: str
    model: str
    policy: str
    learned_policy: bool
    not_learned_reason: str | None
    tasks: int
    completed: int
    reassigned: int
    lost: int
    lost_tasks: list[LostTask]
    rejected_results: int
    aoi_model_mean_s: float | None
    completion_model: float | None
    energy_model_j: float
    utility_model_mean: float | None
    latency_wall_mean_s: float | None
    policy_versions: dict[str, int]
    vehicle_events: list[VehicleEventRow]
    per_task: list[TaskRow]


@dataclass
class DnnStage:
    """Decides, dispatches and accounts for the DNN tasks of one run."""

    session: zenoh.Session
    spec: DnnSpec
    stream: TaskStream
    slot: PolicySlot[Policy]
    tasks_per_target: int = 2
    task_timeout_s: float = 60.0
    policy_name: str = "greedy"
    not_learned: str | None = None
    """Why the run decides without a learned policy (None: it uses one), for the report."""
    notify: Notify = field(default=lambda line: None)
    runs: list[TaskRun] = field(default_factory=list)
    events: list[VehicleEvent] = field(default_factory=list)
    rejected_results: int = 0
    """Frames on the result key that were not their task's result (`_not_its_result`)."""

    def __post_init__(self) -> None:
        self._loop: asyncio.AbstractEventLoop | None = None
        self._pending: dict[str, TaskRun] = {}
        self._dead: set[int] = set()
        """Vehicles whose token is gone; written on zenoh's thread, read on the loop."""
        self._lock = threading.Lock()
        self._submitter = Submitter(self.session)
        self._results = declare_subscriber(self.session, keys.result(self.spec.run, LEADER),
                                           self._on_result)
        self._watcher = VehicleWatcher(self.session, self.spec.run,
                                       on_join=self._on_join, on_leave=self._on_leave)
        self._policy_pub = declare_publisher(self.session, keys.policy(self.spec.run),
                                             Kind.POLICY)
        self.resend_policy: Callable[[], bytes | None] = lambda: None
        """The policy message to re-send to a vehicle that rejoins (the leader's agent's)."""

    async def wait_ready(self, timeout_s: float = 30.0) -> None:
        """Every vehicle's token is up and its assign and tensor keys have a subscriber."""
        self._loop = asyncio.get_running_loop()
        n = self.spec.n_uavs
        ok = await asyncio.to_thread(self._watcher.wait_for,
                                     lambda alive: alive >= set(range(n)), timeout_s)
        if not ok:
            missing = sorted(set(range(n)) - self._watcher.alive)
            raise TimeoutError(f"vehicles {missing} did not join the bus in {timeout_s:g} s")
        probes = [declare_publisher(self.session, key, kind) for v in range(n)
                  for key, kind in ((keys.assign(self.spec.run, v), Kind.ASSIGN),
                                    (keys.tensor(self.spec.run, v), Kind.TENSOR))]
        matched = await asyncio.to_thread(wait_matched, probes, timeout_s)
        if not matched:
            raise TimeoutError("vehicles joined but their subscriptions never arrived")
        for probe in probes:
            probe.undeclare()

    async def on_target(self, event: TargetReached) -> None:
        """The controller's hook: run the tasks of the data collected at `event`'s target."""
        self._loop = asyncio.get_running_loop()
        dispatched = [self._dispatch(task) for task in
                      self.stream.at_target(event.target_id, self.tasks_per_target)]
        runs = [r for r in dispatched if r is not None]
        if runs:
            await asyncio.wait([r.done for r in runs], timeout=self.task_timeout_s)
        for run in runs:
            if not run.done.done():
                self._lose(run, f"no result within {self.task_timeout_s:g} s")

    def _alive(self) -> set[int]:
        with self._lock:
            return set(range(self.spec.n_uavs)) - self._dead

    def _decide(self, task: Task) -> tuple[Assignment, Assignment, int]:
        """(plan, what to run, version): the policy on the task's state without the dead."""
        env = self.stream.env
        assert env.swarm is not None
        alive = self._alive()
        dead = set(range(self.spec.n_uavs)) - alive
        env.swarm.decision = self.stream.without(task, dead)
        actions, version = self.slot.decide(lambda policy: policy.act(task.observations))
        plan = self.stream.decide(task, actions, dead)
        ran = self.stream.score(env.swarm.decision, plan).executed
        if not ran.uavs:
            ran = self.stream.best_single(env.swarm.decision, alive) or ran
        return plan, ran, version

    def _dispatch(self, task: Task) -> TaskRun | None:
        assert self._loop is not None
        plan, ran, version = self._decide(task)
        outcome = self.stream.score(task.decision, ran)
        self.stream.apply(outcome)
        run = TaskRun(task, plan, ran, outcome, version, time.perf_counter(),
                      self._loop.create_future())
        self.runs.append(run)
        if not ran.uavs:
            self._lose(run, "no live follower to run it")
            return run
        self._send(run)
        return run

    def _send(self, run: TaskRun) -> None:
        gen = torch.Generator().manual_seed(run.task.index)
        size = self.spec.input_size
        image = torch.rand(1, 3, size, size, generator=gen)
        msg = AssignmentMsg.of(run.ran, run=self.spec.run, task=run.wire_id, model=self.spec.model,
                               deadline_s=float(run.task.decision.deadline_s),
                               issued_at=time.time(), policy_version=run.policy_version)
        self._pending[run.wire_id] = run
        self._submitter.submit(msg, {"input": image})

    def _on_result(self, sample: zenoh.Sample) -> None:
        frame = decode_tensors(sample.payload.to_bytes())
        self._call(self._finish, frame, time.perf_counter())

    def _finish(self, frame: TensorFrame, at: float) -> None:
        run = self._pending.get(frame.task)
        if run is None or run.done.done():
            return  # a superseded attempt's result, or one after the timeout
        why = _not_its_result(frame, run.ran)
        if why is not None:  # a forgery or a stray: the real result may still come
            self.rejected_results += 1
            log.warning("task %s: result ignored (%s)", run.name, why)
            return
        del self._pending[frame.task]
        run.latency_wall_s = at - run.issued
        run.done.set_result(None)

    def _lose(self, run: TaskRun, reason: str) -> None:
        run.lost_reason = reason
        self._pending.pop(run.wire_id, None)
        if not run.done.done():
            run.done.set_result(None)
        self.notify(f"task {run.name} lost: {reason}")

    def _on_leave(self, vehicle: int) -> None:
        """zenoh's thread: the vehicle is dead from now on; its pending tasks move on the loop."""
        with self._lock:
            self.events.append(VehicleEvent(vehicle, "left", time.time()))
            self._dead.add(vehicle)
        self._call(self._vehicle_left, vehicle)

    def _on_join(self, vehicle: int) -> None:
        with self._lock:
            if vehicle not in self._dead:
                return
            self._dead.discard(vehicle)
            self.events.append(VehicleEvent(vehicle, "rejoined", time.time()))
        self.notify(f"vehicle {vehicle} rejoined the bus")
        message = self.resend_policy()
        if message is not None:  # it missed pushes while down (the bus keeps no queue)
            self._policy_pub.put(message)

    def _call(self, fn: Callable[..., None], *args: object) -> None:
        """Hand a zenoh-thread event to the loop; none is left once the run has ended."""
        loop = self._loop
        if loop is not None and not loop.is_closed():
            loop.call_soon_threadsafe(fn, *args)

    def _vehicle_left(self, vehicle: int) -> None:
        hit = [r for r in self._pending.values() if vehicle in r.ran.uavs]
        self.notify(f"vehicle {vehicle} left the bus; re-planning {len(hit)} pending tasks")
        for run in hit:
            self._replan(run)

    def _replan(self, run: TaskRun) -> None:
        self._pending.pop(run.wire_id, None)
        plan, ran, version = self._decide(run.task)
        run.plan, run.ran, run.policy_version = plan, ran, version
        run.outcome = self.stream.score(run.task.decision, ran)
        run.attempt += 1
        run.reassigned += 1
        if not ran.uavs:
            self._lose(run, "no live follower left to re-plan it on")
        else:
            self._send(run)

    def summary(self) -> DnnSummary:
        """The report's `dnn` object."""
        done = [r for r in self.runs if r.lost_reason is None and r.latency_wall_s is not None]
        lost = [r for r in self.runs if r.lost_reason is not None]
        versions = Counter(r.policy_version for r in self.runs)
        return {
            "run": self.spec.run,
            "model": f"{self.spec.model}@{self.spec.input_size}",
            "policy": self.policy_name,
            "learned_policy": self.not_learned is None,
            "not_learned_reason": self.not_learned,
            "tasks": len(self.runs),
            "completed": len(done),
            "reassigned": sum(r.reassigned > 0 for r in self.runs),
            "lost": len(lost),
            "lost_tasks": [{"task": r.name, "reason": r.lost_reason} for r in lost],
            "rejected_results": self.rejected_results,
            "aoi_model_mean_s": _mean(r.outcome.aoi_s for r in self.runs if r.outcome.completed),
            "completion_model": _mean(float(r.outcome.completed) for r in self.runs),
            "energy_model_j": round(sum(r.outcome.u1 for r in self.runs), 6),
            "utility_model_mean": _mean(r.outcome.utility for r in self.runs),
            "latency_wall_mean_s": _mean(r.latency_wall_s for r in done),
            "policy_versions": {str(v): n for v, n in sorted(versions.items())},
            "vehicle_events": [{"vehicle": e.vehicle, "event": e.event, "at": e.at}
                               for e in self.events],
            "per_task": [_row(r) for r in self.runs],
        }

    def close(self) -> None:
        self._loop = None
        self._watcher.close()
        self._results.undeclare()
        self._policy_pub.undeclare()


def _not_its_result(frame: TensorFrame, ran: Assignment) -> str | None:
    """Why `frame` is not the result of the pipeline `ran`, or None if it is: it must come
    after the last stage, at the last cut, with one trace per stage from the pipeline's own
    UAVs in order."""
    if frame.stage != len(ran.uavs) or frame.cut != str(ran.l_completed):
        return (f"stage {frame.stage} at cut {frame.cut}, expected stage {len(ran.uavs)} at "
                f"cut {ran.l_completed}")
    ran_by = tuple(t.vehicle for t in frame.trace)
    if ran_by != ran.uavs:
        return f"stages traced by {ran_by}, assigned to {ran.uavs}"
    return None


def _mean(values: Iterable[float | None]) -> float | None:
    xs = [v for v in values if v is not None]
    return round(statistics.fmean(xs), 6) if xs else None


def _row(run: TaskRun) -> TaskRow:
    o = run.outcome
    return {
        "task": run.name,
        "target": run.task.target,
        "policy_version": run.policy_version,
        "plan": {"uavs": list(run.plan.uavs), "split_points": list(run.plan.split_points)},
        "ran": {"uavs": list(run.ran.uavs), "split_points": list(run.ran.split_points)},
        "reassigned": run.reassigned,
        "status": "lost" if run.lost_reason else ("completed" if run.latency_wall_s is not None
                                                  else "pending"),
        "deadline_model_s": round(float(run.task.decision.deadline_s), 6),
        "aoi_model_s": round(o.aoi_s, 6),
        "completed_model": o.completed,
        "energy_model_j": round(o.u1, 6),
        "utility_model": round(o.utility, 6),
        "latency_wall_s": (round(run.latency_wall_s, 6) if run.latency_wall_s is not None
                           else None),
    }
