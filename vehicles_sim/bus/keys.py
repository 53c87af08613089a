"""The key layout of a run and the delivery settings chosen for each kind of key.

Layout (documented with the reasons in docs/bus.md):

    swarm/<run>/vehicle/<id>/assign     leader -> follower: a subtask assignment
    swarm/<run>/vehicle/<id>/tensor     follower -> next follower: cut tensors
    swarm/<run>/vehicle/<id>/result     last follower -> leader: the task's output
    swarm/<run>/vehicle/<id>/alive      liveliness token of a vehicle process
    swarm/<run>/policy                  operator -> every vehicle: signed policy
    swarm/<run>/policy/ack/<id>         vehicle -> operator: the version it now runs
    swarm/<run>/controller              liveliness token of the run's controller

`<id>` is the vehicle's index (0 is the leader). The QoS table names zenoh's enum members
as strings so this module imports no zenoh; `session.py` maps them.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import StrEnum
from typing import Literal

_RUN_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")
ROOT = "swarm"


class Kind(StrEnum):
    """The kinds of key a run uses; each has one row in `QOS`."""

    ASSIGN = "assign"
    TENSOR = "tensor"
    RESULT = "result"
    POLICY = "policy"
    POLICY_ACK = "policy_ack"


@dataclass(frozen=True)
class Qos:
    """Delivery settings of one kind of key, by zenoh enum member name."""

    reliability: Literal["RELIABLE", "BEST_EFFORT"]
    priority: Literal["INTERACTIVE_HIGH", "DATA_HIGH", "DATA"]
    congestion: Literal["BLOCK", "DROP"]
    express: bool
    why: str


QOS: dict[Kind, Qos] = {
    Kind.ASSIGN: Qos(
        "RELIABLE", "INTERACTIVE_HIGH", "BLOCK", True,
        "small control message that must overtake tensors in flight; never dropped: a follower "
        "that is alive but never gets its assignment holds the task until it times out, and "
        "DROP did drop bursts of express assignments to one follower on a loaded CPU",
    ),
    Kind.TENSOR: Qos(
        "RELIABLE", "DATA", "BLOCK", False,
        "a dropped cut loses the task, so the sender waits for room; only the sending "
        "follower's own pipeline waits, and a killed peer closes its link at once",
    ),
    Kind.RESULT: Qos(
        "RELIABLE", "DATA_HIGH", "BLOCK", False,
        "the task's output is small and final: never dropped, ahead of other tensors",
    ),
    Kind.POLICY: Qos(
        "RELIABLE", "DATA_HIGH", "DROP", False,
        "megabytes sent to every vehicle at once: one stopped vehicle must not hold the swap "
        "of the others; a vehicle without an ack is sent it again",
    ),
    Kind.POLICY_ACK: Qos(
        "RELIABLE", "INTERACTIVE_HIGH", "DROP", True,
        "tiny, latency decides the hot-swap time; the pusher re-sends on a missing ack",
    ),
}


def check_run(run: str) -> str:
    """A run name is one key chunk: letters, digits, `_ . -` (no `/`, `*`, `$`, `?`, `#`)."""
    if not _RUN_NAME.match(run):
        raise ValueError(f"run name {run!r} must match {_RUN_NAME.pattern}")
    return run


def _vehicle(run: str, vehicle: int) -> str:
    if vehicle < 0:
        raise ValueError(f"vehicle id must be >= 0, got {vehicle}")
    return f"{ROOT}/{check_run(run)}/vehicle/{vehicle}"


def assign(run: str, vehicle: int) -> str:
    return f"{_vehicle(run, vehicle)}/assign"


def tensor(run: str, vehicle: int) -> str:
    return f"{_vehicle(run, vehicle)}/tensor"


def result(run: str, vehicle: int) -> str:
    return f"{_vehicle(run, vehicle)}/result"


def alive(run: str, vehicle: int) -> str:
    return f"{_vehicle(run, vehicle)}/alive"


def alive_pattern(run: str) -> str:
    """Matches every vehicle's liveliness token of the run."""
    return f"{ROOT}/{check_run(run)}/vehicle/*/alive"


def controller(run: str) -> str:
    """The liveliness token of the run's controller: `swarmctl node` vehicles leave the run
    when it goes (`vehicles_sim.bus.nodes`)."""
    return f"{ROOT}/{check_run(run)}/controller"


def policy(run: str) -> str:
    return f"{ROOT}/{check_run(run)}/policy"


def policy_ack(run: str, vehicle: int) -> str:
    if vehicle < 0:
        raise ValueError(f"vehicle id must be >= 0, got {vehicle}")
    return f"{policy(run)}/ack/{vehicle}"


def policy_ack_pattern(run: str) -> str:
    return f"{policy(run)}/ack/*"


def vehicle_of(key: str) -> int:
    """The vehicle id in a per-vehicle key or an ack key; ValueError on any other key."""
    parts = str(key).split("/")
    if len(parts) == 5 and parts[0] == ROOT and parts[2] == "vehicle" and parts[3].isdigit():
        return int(parts[3])
    if len(parts) == 5 and parts[0] == ROOT and parts[2:4] == ["policy", "ack"] and (
        parts[4].isdigit()
    ):
        return int(parts[4])
    raise ValueError(f"key {key!r} names no vehicle")
