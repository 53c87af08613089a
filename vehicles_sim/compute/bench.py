"""The split-execution and hot-swap rows of `swarmctl bench bus`, over real OS processes.

`Fleet` starts follower processes (`python -m vehicles_sim.compute.node` with a policy
agent); the leader's side runs in the calling process. Split: one YOLOv5s task cut at equal
shares of its FLOPs (the shipped profile) over k followers, publish to result, against the
same model run whole in this process; the rounds interleave, so load from other processes
hits every row alike. Hot-swap: from the first put of a signed policy to the last ack of
every follower and the leader, while the leader keeps deciding from its slot; each decision
is checked to come from exactly the policy of the version it reports.
"""

from __future__ import annotations

import queue
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from policies.env.assignment import Assignment
from policies.profile import load_profile
from vehicles_sim.bus import keys
from vehicles_sim.bus.assignment import AssignmentMsg
from vehicles_sim.bus.codec import decode_tensors
from vehicles_sim.bus.config import free_tcp_endpoint, peer_config
from vehicles_sim.bus.liveliness import VehicleWatcher
from vehicles_sim.bus.policy_msg import PolicyMeta, PolicySlot, sign
from vehicles_sim.bus.session import declare_publisher, declare_subscriber, open_session
from vehicles_sim.compute.node import Submitter
from vehicles_sim.compute.vehicle import DnnSpec

RUN = "bench"
MODEL, SIZE = "yolov5s", 640
KEY = b"swarmctl bench bus hot-swap key"


def even_cuts(n_stages: int) -> tuple[int, ...]:
    """Stage ends that give each of `n_stages` stages about the same FLOPs."""
    flops = [b.flops for b in load_profile(MODEL, SIZE).blocks]
    total, cum, cuts = sum(flops), 0.0, []
    for j, f in enumerate(flops[:-1], start=1):
        cum += f
        if len(cuts) < n_stages - 1 and cum >= total * (len(cuts) + 1) / n_stages:
            cuts.append(j)
    return (*cuts, len(flops))


class Fleet:
    """`n` follower processes (vehicles 1..n) linked to this process's hub session."""

    def __init__(self, n: int, key_file: Path):
        self.hub = free_tcp_endpoint()
        self.session = open_session(peer_config(self.hub))
        self.procs = [subprocess.Popen(
            [sys.executable, "-m", "vehicles_sim.compute.node", "--run", RUN,
             "--vehicle", str(v), "--listen", free_tcp_endpoint(), "--connect", self.hub,
             "--model", f"{MODEL}:{SIZE}:0", "--policy-key", str(key_file),
             "--vehicles", str(n + 1)], stdout=subprocess.PIPE, text=True)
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
        while not all(p.matching_status.matching for p in probes):
            time.sleep(0.01)
        for probe in probes:
            probe.undeclare()

    def close(self) -> None:
        for proc in self.procs:
            proc.kill()
            proc.wait()
            if proc.stdout is not None:
                proc.stdout.close()
        self.session.close()


def _timed(fn: Callable[[], None]) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def split_rows(fleet: Fleet, counts: tuple[int, ...], rounds: int) -> list[dict[str, Any]]:
    """Median end-to-end wall latency of one task over k followers, and run whole here."""
    from policies.models import build_model

    model = build_model(MODEL, SIZE, 0)
    image = torch.rand(1, 3, SIZE, SIZE, generator=torch.Generator().manual_seed(0))
    got: queue.Queue[str] = queue.Queue()
    sub = declare_subscriber(fleet.session, keys.result(RUN, 0),
                             lambda s: got.put(decode_tensors(s.payload.to_bytes()).task))
    submitter = Submitter(fleet.session)

    def split(k: int, tag: str) -> None:
        msg = AssignmentMsg.of(Assignment(tuple(range(1, k + 1)), even_cuts(k)), run=RUN,
                               task=tag, model=MODEL, deadline_s=1.0, issued_at=time.time(),
                               policy_version=0)
        submitter.submit(msg, model.initial_state(image))
        if got.get(timeout=120) != tag:
            raise RuntimeError(f"result of another task than {tag}")

    times: dict[str, list[float]] = {"whole": []} | {str(k): [] for k in counts}
    for r in range(rounds + 1):  # round 0 warms every follower up and is not counted
        whole = _timed(lambda: model(image))
        spent = {str(k): _timed(lambda k=k, r=r: split(k, f"r{r}k{k}")) for k in counts}
        if r:
            times["whole"].append(whole)
            for k, t in spent.items():
                times[k].append(t)
    sub.undeclare()
    base = statistics.median(times["whole"])
    rows = [{"setup": "whole, in this process", "followers": 0, "cuts": "-",
             "latency_ms": base * 1e3, "overhead_ms": 0.0, "overhead_pct": 0.0}]
    for k in counts:
        t = statistics.median(times[str(k)])
        rows.append({"setup": f"split over {k} processes", "followers": k,
                     "cuts": ",".join(map(str, even_cuts(k)[:-1])) or "-",
                     "latency_ms": t * 1e3, "overhead_ms": (t - base) * 1e3,
                     "overhead_pct": 100.0 * (t - base) / base})
    return rows


def _checkpoint(directory: Path, n_uavs: int, obs: int, act: int, seed: int) -> Path:
    from policies.actors import make_actor
    from policies.checkpoint import PolicyMeta as CheckpointMeta
    from policies.checkpoint import save_policy
    from policies.maddpg import MADDPGConfig

    torch.manual_seed(seed)
    actor = make_actor("mlp", obs + n_uavs, act, hidden=64)
    save_policy(directory, actor, CheckpointMeta("maddpg", MADDPGConfig(actor="mlp", hidden=64),
                                                 [f"uav_{i}" for i in range(n_uavs)], obs, act,
                                                 made_by="swarmctl bench bus"))
    return directory


def hotswap_rows(fleet: Fleet, rounds: int) -> list[dict[str, Any]]:
    """Push `rounds` versions to every follower and the leader while the leader decides."""
    import numpy as np

    from vehicles_sim.compute.actor_weights import checkpoint_weights, policy_from_weights
    from vehicles_sim.compute.policy_agent import PolicyAgent
    from vehicles_sim.compute.policy_push import Pusher, discover

    n = len(fleet.procs) + 1
    spec = DnnSpec(RUN, n, MODEL, SIZE)
    (obs_shape, act_shape) = spec.shapes
    built: dict[int, Any] = {}

    def build(weights: bytes) -> Any:
        policy = policy_from_weights(weights)
        built[len(built) + 1] = policy
        return policy

    slot: PolicySlot[Any] = PolicySlot(0, None)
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

    took = []
    with tempfile.TemporaryDirectory() as tmp:
        messages = []
        for v in range(1, rounds + 1):
            weights, arch, _, _ = checkpoint_weights(
                _checkpoint(Path(tmp) / str(v), n, obs_shape[0], act_shape[0], v))
            messages.append(sign(PolicyMeta(v, arch, obs_shape, act_shape), weights, KEY))
        worker = threading.Thread(target=decide)
        worker.start()
        for v, message in enumerate(messages, start=1):
            acks, t = pusher.push(message, v, set(range(n)), timeout_s=10)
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
    """`python -m vehicles_sim.compute.bench`: both tables as JSON (for a quick look)."""
    import json

    with tempfile.NamedTemporaryFile() as key:
        key.write(KEY)
        key.flush()
        fleet = Fleet(8, Path(key.name))
        try:
            print(json.dumps({"split": split_rows(fleet, (1, 2, 4, 8), 3),
                              "hotswap": hotswap_rows(fleet, 5)}, indent=1))
        finally:
            fleet.close()


if __name__ == "__main__":
    main()
