"""A vehicle's side of policy hot-swap: verify, build, swap between decisions, ack.

Every vehicle process runs one `PolicyAgent` on `swarm/<run>/policy`. A pushed message is
verified (signature first, then the interface this run decides with), turned into a policy
by `build`, and installed in the vehicle's `PolicySlot`, which only ever swaps whole
between two decisions. The agent then acks on `swarm/<run>/policy/ack/<id>` with the
version it runs; a refused message is logged with its reason, acked with that reason, and
the running policy stays. `swarm/<run>/policy/status/<id>` answers queries with the same
ack (`swarmctl policy status`).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Generic, TypeVar, get_args

import zenoh

from policies.actors import ActorKind
from policies.set_actor import SET_SHAPES, set_architecture
from vehicles_sim.bus import keys
from vehicles_sim.bus.keys import Kind
from vehicles_sim.bus.policy_msg import (
    Interfaces,
    PolicyAck,
    PolicyRejected,
    PolicySlot,
    encode_ack,
    message_digest,
    verify,
)
from vehicles_sim.bus.session import LoggedCallback, declare_publisher, declare_subscriber

log = logging.getLogger(__name__)

NO_KEY = "no-key"
"""Ack reason of a vehicle started without a policy key: it cannot check any signature."""
BUILD_FAILED = "bad-policy"
"""Ack reason when verified weights do not load into the actor they describe."""
def interfaces(obs_shape: tuple[int, ...], act_shape: tuple[int, ...]) -> Interfaces:
    """What a vehicle of this run can swap in: the fixed-size actor kinds
    `policies.checkpoint.build_actor` rebuilds, with the run's shapes, and the any-swarm
    scorers, whose one token in and one score out fit every run."""
    fixed = {kind: (obs_shape, act_shape) for kind in get_args(ActorKind)}
    return {**fixed, **{set_architecture(kind): SET_SHAPES for kind in get_args(ActorKind)}}


def status_key(run: str, vehicle: int) -> str:
    """`swarm/<run>/policy/status/<id>`: the queryable naming a vehicle's running version."""
    return f"{keys.policy(run)}/status/{vehicle}"


def status_pattern(run: str) -> str:
    return f"{keys.policy(run)}/status/*"


P = TypeVar("P")


class PolicyAgent(Generic[P]):
    """Serves pushes and status queries for one vehicle's `slot`; `build` makes the slot's
    policy from verified weights and the architecture the message declares."""

    def __init__(self, session: zenoh.Session, run: str, vehicle: int, slot: PolicySlot[P],
                 key: bytes | None, obs_shape: tuple[int, ...], act_shape: tuple[int, ...],
                 build: Callable[[bytes, str], P]):
        self.run, self.vehicle, self.slot = run, vehicle, slot
        self._key, self._shapes, self._build = key, (obs_shape, act_shape), build
        self._lock = threading.Lock()
        self.accepted: bytes | None = None
        """The last message installed, kept to re-send to a vehicle that rejoins."""
        self.rejections: list[tuple[int | None, str]] = []
        """(pushed version if known, reason) of every refused message."""
        self._ack = declare_publisher(session, keys.policy_ack(run, vehicle), Kind.POLICY_ACK)
        self._sub = declare_subscriber(session, keys.policy(run), self._on_policy)
        self._queryable = session.declare_queryable(
            status_key(run, vehicle), LoggedCallback(self._on_status, status_key(run, vehicle)))

    def _on_policy(self, sample: zenoh.Sample) -> None:
        data = sample.payload.to_bytes()
        with self._lock:  # one push at a time: a re-sent copy must not race the first
            ack = self.handle(data)
        self._ack.put(encode_ack(ack))

    def handle(self, data: bytes) -> PolicyAck:
        """Verify, build and swap; the ack says what now runs and why a push was refused."""
        pushed = None
        try:
            if self._key is None:
                raise PolicyRejected(NO_KEY, "this vehicle was started without a policy key")
            msg = verify(data, self._key, interfaces(*self._shapes))
            pushed = msg.meta.version
            if msg.meta.version != self.slot.version:
                try:
                    policy = self._build(msg.weights, msg.meta.architecture)
                except (ValueError, RuntimeError, KeyError) as exc:
                    raise PolicyRejected(BUILD_FAILED, f"weights do not load: {exc}") from None
                self.slot.swap(msg.meta.version, policy)
                self.accepted = data
                log.info("vehicle %d: now deciding with policy version %d", self.vehicle,
                         msg.meta.version)
        except PolicyRejected as exc:
            self.rejections.append((pushed, exc.reason))
            log.warning("vehicle %d: %s; still running version %d", self.vehicle, exc,
                        self.slot.version)
            return PolicyAck(self.vehicle, self.slot.version, pushed or 0, exc.reason,
                             message_digest(data))
        return PolicyAck(self.vehicle, self.slot.version, pushed, digest=message_digest(data))

    def _on_status(self, query: zenoh.Query) -> None:
        version = self.slot.version
        query.reply(status_key(self.run, self.vehicle),
                    encode_ack(PolicyAck(self.vehicle, version, version)))

    def close(self) -> None:
        self._queryable.undeclare()
        self._sub.undeclare()
        self._ack.undeclare()
