"""Vehicle liveliness: each vehicle process holds a token; the leader watches them all.

A killed process closes its sockets at once and its peers drop the token within
milliseconds (docs/bus.md), which is how a leader notices a lost follower well within 1 s.
A stopped (SIGSTOP) process keeps its token until the lease expires (about 10 s).
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import zenoh

from vehicles_sim.bus import keys
from vehicles_sim.bus.session import LoggedCallback


def declare_alive(session: zenoh.Session, run: str, vehicle: int) -> zenoh.LivelinessToken:
    """Hold `swarm/<run>/vehicle/<id>/alive` for as long as the token (or process) lives."""
    return session.liveliness().declare_token(keys.alive(run, vehicle))


class VehicleWatcher:
    """Tracks which vehicles of a run are alive and reports joins and leaves.

    Tokens present when the watcher starts are reported as joins (history), so a leader
    that starts after its followers still sees them.
    """

    def __init__(
        self,
        session: zenoh.Session,
        run: str,
        on_join: Callable[[int], None] | None = None,
        on_leave: Callable[[int], None] | None = None,
    ):
        self._on_join = on_join
        self._on_leave = on_leave
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self._alive: set[int] = set()
        self.callback = LoggedCallback(self._on_sample, keys.alive_pattern(run))
        self._subscriber = session.liveliness().declare_subscriber(
            keys.alive_pattern(run), self.callback, history=True
        )

    @property
    def alive(self) -> frozenset[int]:
        with self._lock:
            return frozenset(self._alive)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        vehicle = keys.vehicle_of(str(sample.key_expr))
        joined = sample.kind == zenoh.SampleKind.PUT
        with self._changed:
            if joined:
                self._alive.add(vehicle)
            else:
                self._alive.discard(vehicle)
            self._changed.notify_all()
        handler = self._on_join if joined else self._on_leave
        if handler is not None:
            handler(vehicle)

    def wait_for(self, predicate: Callable[[frozenset[int]], bool], timeout: float) -> bool:
        """Block until `predicate(alive)` holds; False after `timeout` seconds."""
        with self._changed:
            return self._changed.wait_for(lambda: predicate(frozenset(self._alive)), timeout)

    def close(self) -> None:
        self._subscriber.undeclare()
