"""Opening zenoh sessions and declaring publishers and subscribers with the per-key QoS.

zenoh runs callbacks on its own threads and prints, then swallows, their exceptions; every
callback we hand it goes through `LoggedCallback`, so a failure is logged with its
traceback and counted.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterable
from typing import Any, Generic, TypedDict, TypeVar

import zenoh

from vehicles_sim.bus.config import to_zenoh
from vehicles_sim.bus.keys import QOS, Kind

log = logging.getLogger(__name__)

T = TypeVar("T")


def open_session(config: dict[str, Any]) -> zenoh.Session:
    """Open a session from one of `config.py`'s dicts."""
    return zenoh.open(to_zenoh(config))


class QosOptions(TypedDict):
    """`declare_publisher`'s QoS keyword arguments."""

    reliability: zenoh.Reliability
    priority: zenoh.Priority
    congestion_control: zenoh.CongestionControl
    express: bool


def qos_options(kind: Kind) -> QosOptions:
    """`declare_publisher` keyword arguments for a kind of key (the table in keys.py)."""
    qos = QOS[kind]
    return {
        "reliability": getattr(zenoh.Reliability, qos.reliability),
        "priority": getattr(zenoh.Priority, qos.priority),
        "congestion_control": getattr(zenoh.CongestionControl, qos.congestion),
        "express": qos.express,
    }


def declare_publisher(session: zenoh.Session, key: str, kind: Kind) -> zenoh.Publisher:
    return session.declare_publisher(key, **qos_options(kind))


def wait_matched(publishers: Iterable[zenoh.Publisher], timeout_s: float,
                 poll_s: float = 0.005) -> bool:
    """Wait until every publisher has a matching subscriber; False if not all had one in
    `timeout_s`.

    A put with no route is dropped, and zenoh keeps no queue for it. A peer that has just
    (re)joined may be handed work before the subscriptions of the peers it must answer have
    reached it: the leader sees the new peer's subscribers first, since each side declares
    its own over the link independently.
    """
    pending = list(publishers)
    deadline = time.monotonic() + timeout_s
    # The stub types matching_status as a bool; zenoh 1.10 returns a MatchingStatus.
    while not all(p.matching_status.matching for p in pending):  # type: ignore[attr-defined]
        if time.monotonic() >= deadline:
            return False
        time.sleep(poll_s)
    return True


class LoggedCallback(Generic[T]):
    """Wraps a zenoh callback: exceptions are logged with a traceback and counted."""

    def __init__(self, callback: Callable[[T], None], what: str):
        self._callback = callback
        self._what = what
        self._lock = threading.Lock()
        self.failures = 0

    def __call__(self, item: T) -> None:
        try:
            self._callback(item)
        except Exception:
            with self._lock:
                self.failures += 1
            log.exception("callback for %s failed", self._what)


def declare_subscriber(
    session: zenoh.Session, key: str, callback: Callable[[zenoh.Sample], None]
) -> zenoh.Subscriber[None]:
    """A subscriber whose callback's exceptions are logged, not swallowed."""
    return session.declare_subscriber(key, LoggedCallback(callback, key))
