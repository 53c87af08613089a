"""The operator's side of hot-swap: ask every vehicle its version, push, gather the acks.

Used by `swarmctl policy` and by the hot-swap rows of `swarmctl bench bus`. A push goes to
`swarm/<run>/policy` once; a vehicle that has not acked after `resend_s` is sent it again
(policy messages are sent with congestion DROP, and a vehicle that was down missed it).
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import zenoh
from safetensors.torch import load_file, save

from policies.checkpoint import POLICY_WEIGHTS, read_policy_meta, resolve_policy_dir
from policies.set_actor import SET_SHAPES, is_set_policy, set_architecture, set_policy_meta
from vehicles_sim.bus import keys
from vehicles_sim.bus.keys import Kind
from vehicles_sim.bus.policy_msg import PolicyAck, decode_ack, message_digest
from vehicles_sim.bus.session import declare_publisher, declare_subscriber
from vehicles_sim.compute.actor_weights import POLICY_JSON, Shape
from vehicles_sim.compute.policy_agent import status_pattern


def checkpoint_weights(directory: str | Path) -> tuple[bytes, str, Shape, Shape]:
    """A policy checkpoint directory (or a shipped name) as message weights: fixed-size or
    any-swarm (`policies.set_actor`).

    Returns the safetensors bytes, the architecture name and the observation / action shapes
    a vehicle checks before it swaps.
    """
    root = resolve_policy_dir(directory)
    tensors = load_file(str(root / POLICY_WEIGHTS))
    if is_set_policy(root):
        meta_json = set_policy_meta(root)
        data = save(tensors, metadata={POLICY_JSON: json.dumps(meta_json)})
        return (data, set_architecture(meta_json["config"]["actor"]), *SET_SHAPES)
    meta = read_policy_meta(directory)
    data = save(tensors, metadata={POLICY_JSON: meta.to_json()})
    return data, meta.config.actor, (meta.obs_dim,), (meta.n_actions,)


def query_status(session: zenoh.Session, run: str, timeout_s: float = 2.0) -> dict[int, PolicyAck]:
    """Every vehicle's running version, by vehicle id (those that answered in time)."""
    out: dict[int, PolicyAck] = {}
    for reply in session.get(status_pattern(run), timeout=timeout_s):
        if reply.ok is not None:
            ack = decode_ack(reply.ok.payload.to_bytes())
            out[ack.vehicle] = ack
    return out


def discover(session: zenoh.Session, run: str, count: int | None = None,
             timeout_s: float = 3.0) -> dict[int, PolicyAck]:
    """Query until `count` vehicles answer, or (count None) until two queries agree.

    A session that has just opened learns the vehicles' queryables a moment later, so one
    query may find none or some of them.
    """
    deadline = time.monotonic() + timeout_s
    status: dict[int, PolicyAck] = {}
    while time.monotonic() < deadline:
        now = query_status(session, run, timeout_s=1.0)
        if (count is not None and len(now) >= count) or (
                count is None and now and set(now) == set(status)):
            return now
        status = now
        time.sleep(0.1)
    return status


class Pusher:
    """Pushes policy messages to a run and times them to the last ack."""

    def __init__(self, session: zenoh.Session, run: str):
        self.run = run
        self._pub = declare_publisher(session, keys.policy(run), Kind.POLICY)
        self._cond = threading.Condition()
        self._acks: dict[int, PolicyAck] = {}
        self._digest = ""
        self._sub = declare_subscriber(session, keys.policy_ack_pattern(run), self._on_ack)

    def _on_ack(self, sample: zenoh.Sample) -> None:
        ack = decode_ack(sample.payload.to_bytes())
        with self._cond:
            if ack.digest == self._digest:  # an answer to this push, not a late one
                self._acks[ack.vehicle] = ack
                self._cond.notify_all()

    def push(self, message: bytes, vehicles: set[int], timeout_s: float = 5.0,
             resend_s: float = 1.0) -> tuple[dict[int, PolicyAck], float]:
        """Send `message` until each of `vehicles` acked it or time ran out.

        Returns the acks and the seconds from the first send to the last ack.
        """
        with self._cond:
            self._acks, self._digest = {}, message_digest(message)
        start = time.perf_counter()
        deadline, last = start + timeout_s, start
        self._pub.put(message)

        def answered() -> bool:
            return all(v in self._acks for v in vehicles)

        with self._cond:
            while not answered():
                now = time.perf_counter()
                if now >= deadline:
                    break
                if now - last >= resend_s:
                    self._pub.put(message)
                    last = now
                self._cond.wait(min(deadline, last + resend_s) - now)
            took = time.perf_counter() - start
            return dict(self._acks), took

    def close(self) -> None:
        self._sub.undeclare()
        self._pub.undeclare()
