"""The split-execution and hot-swap rows of `swarmctl bench bus`, over real OS processes.

`Fleet` starts follower processes (`python -m vehicles_sim.compute` with a policy
agent); the leader's side runs in the calling process. Split: one YOLOv5s task cut at equal
shares of its FLOPs (the shipped profile) over k followers, publish to result, against the
same model run whole in this process; the rounds interleave, so load from other processes
hits every row alike. Each stage times its own compute inside its process and the trace
comes back with the result, so the bus and codec's share is measured, not inferred.
Hot-swap: from the first put of a signed policy to the last ack of every follower and the
leader, while the leader keeps deciding from its slot; each decision is checked to come
from exactly the policy of the version it reports.
"""

from __future__ import annotations

import queue
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, TypedDict

import torch
import zenoh

from policies.env.assignment import Assignment
from policies.policy import Policy
from policies.profile import load_profile
from policies.torch_state import torch_settings
from swarmctl.dnn.submit import Submitter
from vehicles_sim.bus import keys
from vehicles_sim.bus.assignment import AssignmentMsg
from vehicles_sim.bus.codec import StageTrace, TensorFrame, decode_tensors
from vehicles_sim.bus.config import free_tcp_endpoint, peer_config
from vehicles_sim.bus.liveliness import VehicleWatcher
from vehicles_sim.bus.policy_msg import PolicyHeader, PolicySlot, sign
from vehicles_sim.bus.session import (
    declare_publisher,
    declare_subscriber,
    open_session,
    wait_matched,
)
from vehicles_sim.bus.shm import ShmTensorEncoder
from vehicles_sim.compute.vehicle_compute import DnnSpec

if TYPE_CHECKING:
    from policies.models import SplitModel

RUN = "bench"
MODEL, SIZE = "yolov5s", 640
KEY = b"swarmctl bench bus hot-swap key"
DECISION_PERIOD_S = 0.001
"""The hot-swap bench's leader decides at 1 kHz, 100x the environment's 0.1 s cycle. A loop
with no pause (~200 000 decisions/s) held the GIL from the pusher and the ack callbacks in the
same process and turned their wake-ups into seconds-long tails."""


def even_cuts(n_stages: int) -> tuple[int, ...]:
    """Stage ends that give each of `n_stages` stages about the same FLOPs."""
    flops = [b.flops for b in load_profile(MODEL, SIZE).blocks]
    total, cum = sum(flops), 0.0
    cuts: list[int] = []
    for j, f in enumerate(flops[:-1], start=1):
        cum += f
        if len(cuts) < n_stages - 1 and cum >= total * (len(cuts) + 1) / n_stages:
            cuts.append(j)
    return (*cuts, len(flops))


class Fleet:
    """`n` follower processes (vehicles 1..n) linked to this process's hub session.

    `threads` > 0 sets torch's intra-op threads in every follower (0: torch's default).
    """

    def __init__(self, n: int, key_file: Path, threads: int = 0):
        self.hub = free_tcp_endpoint()
        self.session = open_session(peer_config(self.hub))
        self.procs = [subprocess.Popen(
            [sys.executable, "-m", "vehicles_sim.compute", "--run", RUN,
             "--vehicle", str(v), "--listen", free_tcp_endpoint(), "--connect", self.hub,
             "--model", f"{MODEL}:{SIZE}:0", "--policy-key", str(key_file),
             "--vehicles", str(n + 1), "--threads", str(threads)],
            stdout=subprocess.PIPE, text=True)
            for v in range(1, n + 1)]
        for proc in self.procs:
            assert proc.stdout is not None
            if proc.stdout.readline().strip() != "ready":
                raise RuntimeError("a follower process failed to start")
        watcher = VehicleWatcher(self.session, RUN)
        if not watcher.wait_for(lambda alive: alive >= set(range(1, n + 1)), 30):
            raise RuntimeError("followers did not join the bus")
        watcher.close()
        probes = [declare_publisher(self.session, keys.tensor(RUN, v), keys.Kind.TENSOR)
                  for v in range(1, n + 1)]
        if not wait_matched(probes, 30):
            raise RuntimeError("followers joined but their subscriptions never arrived")
        for probe in probes:
            probe.undeclare()

    def close(self) -> None:
        for proc in self.procs:
            proc.kill()
            proc.wait()
            if proc.stdout is not None:
                proc.stdout.close()
        self.session.close()


@dataclass(frozen=True)
class SplitRun:
    """One task run split: the leader's instants (`time.time()`) and the stages' trace."""

    submitted: float
    """Just before the assignments and the input frame were put."""
    arrived: float
    """The result's callback began."""
    decoded: float
    done: float
    """The leader's main thread had the result."""
    trace: tuple[StageTrace, ...]

    @property
    def latency_s(self) -> float:
        return self.done - self.submitted

    @property
    def compute_s(self) -> float:
        """Σ stage compute: what the followers spent in the model's blocks."""
        return sum(t.compute_s for t in self.trace)


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else float("nan")


def copy_cost_s(encoder: ShmTensorEncoder, frame: TensorFrame, reps: int = 5) -> float:
    """Median time to encode `frame` into a shared-memory chunk here (both sender copies)."""
    times = []
    for _ in range(reps + 1):
        start = time.perf_counter()
        encoder.encode(frame)
        times.append(time.perf_counter() - start)
    return statistics.median(times[1:])


class Splitter:
    """Runs one YOLOv5s task over followers 1..k from the fleet's hub and times it."""

    def __init__(self, fleet: Fleet, image: torch.Tensor, model: SplitModel):
        self._model, self._state = model, model.initial_state(image)
        self._got: queue.Queue[tuple[TensorFrame, float, float]] = queue.Queue()
        self._sub = declare_subscriber(fleet.session, keys.result(RUN, 0), self._on_result)
        self._submitter = Submitter(fleet.session)

    def _on_result(self, sample: zenoh.Sample) -> None:
        arrived = time.time()
        frame = decode_tensors(sample.payload.to_bytes())
        self._got.put((frame, arrived, time.time()))

    def run(self, k: int, tag: str) -> SplitRun:
        msg = AssignmentMsg.of(Assignment(tuple(range(1, k + 1)), even_cuts(k)), run=RUN,
                               task=tag, model=MODEL, deadline_s=1.0, issued_at=time.time(),
                               policy_version=0)
        submitted = time.time()
        self._submitter.submit(msg, self._state)
        frame, arrived, decoded = self._got.get(timeout=120)
        done = time.time()
        if frame.task != tag or len(frame.trace) != k:
            raise RuntimeError(f"result of task {frame.task} with {len(frame.trace)} stages, "
                               f"expected {tag} with {k}")
        return SplitRun(submitted, arrived, decoded, done, frame.trace)

    def cut_states(self, k: int) -> list[dict[str, torch.Tensor]]:
        """The tensors crossing each cut of the k-way split, the input first, the output last."""
        states, state, start = [self._state], self._state, 0
        for stop in even_cuts(k):
            state = self._model.run(start, stop, state)
            states.append(state)
            start = stop
        return states

    def close(self) -> None:
        self._sub.undeclare()


class SplitRow(TypedDict):
    """One row of the split table: the task whole here, or split over k followers."""

    setup: str
    followers: int
    cuts: str
    whole_ms: float
    compute_ms: float
    latency_ms: float
    overhead_ms: float
    overhead_pct: float
    vs_whole_pct: float


class StageRow(TypedDict):
    """One stage of the profiled split (the leader's result last)."""

    stage: str
    in_mb: float
    hop_ms: float
    copy_ms: float
    decode_ms: float
    wait_ms: float
    compute_ms: float | None


class HotswapRow(TypedDict):
    vehicles: int
    pushes: int
    swap_p50_ms: float
    swap_max_ms: float
    decisions: int
    lost: int
    mixed: int


def split_rows(fleet: Fleet, counts: tuple[int, ...], rounds: int, threads: int = 0,
               warmup: int = 2) -> tuple[list[SplitRow], list[StageRow]]:
    """The split table and, for the 4-way split (else the largest k), where its time goes.

    Per k: whole-in-this-process latency, Σ stage compute (each stage timed inside its
    process), end-to-end split latency, overhead = end-to-end − Σ compute (bus, codec,
    hand-offs) as % of Σ compute, and the old definition (end-to-end vs whole). `warmup`
    rounds run every slice and the whole model before the clock counts; `threads` > 0 sets
    torch's threads here, for the bench's duration, as the fleet was started with.
    """
    with torch_settings(threads=threads):
        return _split_rows(fleet, counts, rounds, warmup)


def _split_rows(fleet: Fleet, counts: tuple[int, ...], rounds: int,
                warmup: int) -> tuple[list[SplitRow], list[StageRow]]:
    from policies.models import build_model

    model = build_model(MODEL, SIZE, 0)
    image = torch.rand(1, 3, SIZE, SIZE, generator=torch.Generator().manual_seed(0))
    splitter = Splitter(fleet, image, model)
    whole: list[float] = []
    runs: dict[int, list[SplitRun]] = {k: [] for k in counts}
    try:
        for r in range(warmup + rounds):
            start = time.perf_counter()
            model(image)
            took = time.perf_counter() - start
            done = {k: splitter.run(k, f"r{r}k{k}") for k in counts}
            if r >= warmup:
                whole.append(took)
                for k, run in done.items():
                    runs[k].append(run)
        profiled = 4 if 4 in counts else max(counts)
        profile = _profile_rows(runs[profiled], splitter.cut_states(profiled), profiled)
    finally:
        splitter.close()
    base = _median(whole)
    rows: list[SplitRow] = [{"setup": "whole, in this process", "followers": 0, "cuts": "-",
             "whole_ms": base * 1e3, "compute_ms": base * 1e3, "latency_ms": base * 1e3,
             "overhead_ms": 0.0, "overhead_pct": 0.0, "vs_whole_pct": 0.0}]
    for k in counts:
        e2e = _median([run.latency_s for run in runs[k]])
        comp = _median([run.compute_s for run in runs[k]])
        over = _median([run.latency_s - run.compute_s for run in runs[k]])
        rows.append({"setup": f"split over {k}", "followers": k,
                     "cuts": ",".join(map(str, even_cuts(k)[:-1])) or "-",
                     "whole_ms": base * 1e3, "compute_ms": comp * 1e3, "latency_ms": e2e * 1e3,
                     "overhead_ms": over * 1e3, "overhead_pct": 100.0 * over / comp,
                     "vs_whole_pct": 100.0 * (e2e - base) / base})
    return rows, profile


def _profile_rows(runs: list[SplitRun], states: list[dict[str, torch.Tensor]],
                  k: int) -> list[StageRow]:
    """Per stage (and the leader last): the hop into it, decode, hand-off and compute.

    hop: from the sender's compute end (the leader's submit for stage 1) to the frame's
    callback: encode, shared-memory write, put and transfer. copy: the sender's encode and
    shared-memory write of the same tensors, timed here. decode: `to_bytes` and decode.
    wait: decoded to the worker's start (the leader: to its main thread).
    """
    cuts, encoder = (0, *even_cuts(k)), ShmTensorEncoder()
    rows: list[StageRow] = []
    for j in range(k + 1):
        stage = j < k

        def hop(run: SplitRun, j: int = j) -> float:
            sent = run.submitted if j == 0 else run.trace[j - 1].computed
            return (run.trace[j].arrived if j < k else run.arrived) - sent

        def part(run: SplitRun, j: int = j) -> tuple[float, float, float]:
            if j < k:
                t = run.trace[j]
                return t.decoded - t.arrived, t.started - t.decoded, t.compute_s
            return run.decoded - run.arrived, run.done - run.decoded, float("nan")

        frame = TensorFrame("profile", j, str(cuts[j]), states[j])
        nbytes = sum(t.numel() * t.element_size() for t in states[j].values())
        rows.append({
            "stage": f"{j + 1}: blocks {cuts[j]}-{cuts[j + 1]}" if stage else "leader: result",
            "in_mb": nbytes / 1e6,
            "hop_ms": _median([hop(run) for run in runs]) * 1e3,
            "copy_ms": copy_cost_s(encoder, frame) * 1e3,
            "decode_ms": _median([part(run)[0] for run in runs]) * 1e3,
            "wait_ms": _median([part(run)[1] for run in runs]) * 1e3,
            "compute_ms": _median([part(run)[2] for run in runs]) * 1e3 if stage else None})
    return rows


def _checkpoint(directory: Path, n_uavs: int, obs: int, act: int, seed: int) -> Path:
    from policies.actors import make_actor
    from policies.checkpoint import PolicyMeta, save_policy
    from policies.maddpg import MADDPGConfig

    with torch_settings(seed=seed):
        actor = make_actor("mlp", obs + n_uavs, act, hidden=64)
    save_policy(directory, actor, PolicyMeta("maddpg", MADDPGConfig(actor="mlp", hidden=64),
                                                 [f"uav_{i}" for i in range(n_uavs)], obs, act,
                                                 made_by="swarmctl bench bus"))
    return directory


def hotswap_rows(fleet: Fleet, rounds: int) -> list[HotswapRow]:
    """Push `rounds` versions to every follower and the leader while the leader decides."""
    import numpy as np

    from swarmctl.dnn.policy_push import Pusher, checkpoint_weights, discover
    from vehicles_sim.compute.actor_weights import policy_from_weights
    from vehicles_sim.compute.policy_agent import PolicyAgent

    n = len(fleet.procs) + 1
    spec = DnnSpec(RUN, n, MODEL, SIZE)
    (obs_shape, act_shape) = spec.shapes
    built: dict[int, Policy] = {}

    def build(weights: bytes, architecture: str) -> Policy:
        policy = policy_from_weights(weights, architecture)
        built[len(built) + 1] = policy
        return policy

    slot: PolicySlot[Policy | None] = PolicySlot(0, None)
    agent = PolicyAgent(fleet.session, RUN, 0, slot, KEY, obs_shape, act_shape, build)
    pusher = Pusher(fleet.session, RUN)
    discover(fleet.session, RUN, count=n)
    obs = {f"uav_{i}": np.zeros(obs_shape, np.float32) for i in range(n)}
    stop, decisions, tried = threading.Event(), [], [0]

    def decide() -> None:
        while not stop.is_set():
            tried[0] += 1
            (policy, _), version = slot.decide(
                lambda p: (p, p.act(obs) if p is not None else None))
            decisions.append((version, policy))
            time.sleep(DECISION_PERIOD_S)

    took = []
    with tempfile.TemporaryDirectory() as tmp:
        messages = []
        for v in range(1, rounds + 1):
            weights, arch, _, _ = checkpoint_weights(
                _checkpoint(Path(tmp) / str(v), n, obs_shape[0], act_shape[0], v))
            messages.append(sign(PolicyHeader(v, arch, obs_shape, act_shape), weights, KEY))
        worker = threading.Thread(target=decide)
        worker.start()
        for v, message in enumerate(messages, start=1):
            acks, t = pusher.push(message, set(range(n)), timeout_s=10)
            if not all(acks.get(u) and acks[u].running == v for u in range(n)):
                raise RuntimeError(f"version {v}: not every vehicle acked it: {acks}")
            took.append(t)
            time.sleep(0.05)
        stop.set()
        worker.join()
    pusher.close()
    agent.close()
    mixed = sum(policy is not built.get(version) for version, policy in decisions if version)
    return [{"vehicles": n, "pushes": rounds, "swap_p50_ms": statistics.median(took) * 1e3,
             "swap_max_ms": max(took) * 1e3, "decisions": len(decisions),
             "lost": tried[0] - len(decisions), "mixed": mixed}]


def main() -> None:
    """`python -m swarmctl.bench.bus_fleet`: both tables as JSON (for a quick look)."""
    import json

    with tempfile.NamedTemporaryFile() as key:
        key.write(KEY)
        key.flush()
        fleet = Fleet(8, Path(key.name), threads=1)
        try:
            print(json.dumps({"split": split_rows(fleet, (1, 2, 4, 8), 3, threads=1),
                              "hotswap": hotswap_rows(fleet, 5)}, indent=1))
        finally:
            fleet.close()


if __name__ == "__main__":
    main()
