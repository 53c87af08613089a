"""`swarmctl run --nodes`: fly the vehicles that `swarmctl node` processes announce on the bus.

The run finds the mission's vehicles by their announcements (`vehicles_sim.bus.nodes`),
checks that they are what it needs (`problems`, pure), declares its own liveliness token and
joins every vehicle to the run. The join names the ports the controller listens on, as
`--attach` does: vehicle i sends to HOST:BASE+i (MAVSDK's udpin port) and HOST:GCS (the
ground port), so the nodes need not know the controller's address beforehand. Every DNN
stage then runs on the nodes; this process starts no vehicle and no compute node. When the
run ends (or dies) its token goes and the vehicles leave the run.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from swarmctl.errors import UserError
from vehicles_sim.bus import keys
from vehicles_sim.bus.nodes import (
    Announcement,
    DnnJoin,
    JoinRequest,
    NodeProtocolError,
    announcements_pattern,
    decode_announcement_key,
    decode_join_reply,
    encode_message,
    format_address,
    join_key,
    model_tag,
)

if TYPE_CHECKING:
    import zenoh

    from swarmctl.mission.files import Mission

log = logging.getLogger(__name__)

POLL_S = 0.25
JOIN_TIMEOUT_S = 20.0
"""A join builds the vehicle's compute node and policy agent: well under a second each, but
one node process handles its vehicles' joins in turn."""


@dataclass(frozen=True)
class NodesRequest:
    """What `--nodes` needs: how long to wait, and where this controller's MAVLink listens."""

    timeout_s: float
    speedup: float
    host: str
    base_port: int
    """Vehicle i sends its offboard stream to `host`:`base_port` + i."""
    gcs_port: int

    def sends_to(self, vehicle: int) -> tuple[str, ...]:
        return (format_address(self.host, self.base_port + vehicle),
                format_address(self.host, self.gcs_port))


def missing(vehicles: int, found: dict[int, list[Announcement]]) -> list[int]:
    return [i for i in range(vehicles) if not found.get(i)]


def problems(vehicles: int, found: dict[int, list[Announcement]], speedup: float,
             dnn: DnnJoin | None) -> list[str]:
    """Why the announced vehicles 0..N-1 cannot fly this run (empty: they can)."""
    out = []
    tag = model_tag(dnn.model, dnn.input_size) if dnn else None
    for i in range(vehicles):
        seen = found.get(i, [])
        if len({a.mavlink for a in seen}) > 1:
            out.append(f"vehicle {i} is announced by more than one node "
                       f"({', '.join(sorted({a.mavlink for a in seen}))}): stop all but one")
            continue
        if not seen:
            continue
        a = seen[0]
        if a.sysid != i + 1:
            out.append(f"vehicle {i} announces MAVLink sysid {a.sysid}, not {i + 1}")
        if a.run is not None:
            out.append(f"vehicle {i} is flying run {a.run}")
        if tag is not None and tag not in a.models:
            out.append(f"vehicle {i} holds {', '.join(a.models)}, not this run's {tag} "
                       "(swarmctl node --model)")
        if a.speedup != speedup:
            out.append(f"vehicle {i} runs at speed-up {a.speedup:g}, this run at {speedup:g} "
                       "(--speedup)")
    return out


def announced(session: zenoh.Session) -> dict[int, list[Announcement]]:
    """Every announcement on the bus now, by vehicle id (a malformed one is logged, skipped)."""
    found: dict[int, list[Announcement]] = {}
    for reply in session.liveliness().get(announcements_pattern(), timeout=5.0):
        if reply.ok is None:
            continue
        try:
            a = decode_announcement_key(str(reply.ok.key_expr))
        except NodeProtocolError as exc:
            log.warning("ignored a node announcement: %s", exc)
            continue
        found.setdefault(a.vehicle, []).append(a)
    return found


def refuse_if_announced(session: zenoh.Session, vehicles: Iterable[int]) -> None:
    """A run that builds its own compute nodes must not run beside `swarmctl node` vehicles
    of the same ids: each stage would run twice, and latency more than quadrupled."""
    found = announced(session)
    ids = sorted(i for i in vehicles if found.get(i))
    if ids:
        raise UserError(f"{_which(ids)} `swarmctl node` vehicles on this bus: fly them with "
                        "--nodes (a compute node of this run beside each would run every stage "
                        "twice)")


def discover(session: zenoh.Session, vehicles: int, request: NodesRequest,
             dnn: DnnJoin | None) -> dict[int, Announcement]:
    """Wait for vehicles 0..N-1 to be announced; a UserError names the missing or unfit."""
    deadline = time.monotonic() + request.timeout_s
    while missing(vehicles, found := announced(session)):
        if time.monotonic() >= deadline:
            here = sorted(found)
            raise UserError(
                f"--nodes: {_which(missing(vehicles, found))} not on the bus after "
                f"{request.timeout_s:g} s (announced: {_ids(here) if here else 'none'}); start "
                "`swarmctl node --ids ...` for them on the same router")
        time.sleep(POLL_S)
    errors = problems(vehicles, found, request.speedup, dnn)
    if errors:
        raise UserError("--nodes: " + "; ".join(errors))
    return {i: found[i][0] for i in range(vehicles)}


class JoinedNodes:
    """Context manager: the mission's vehicles found and joined to `run`, left on exit."""

    def __init__(self, session: zenoh.Session, run: str, vehicles: int, request: NodesRequest,
                 dnn: DnnJoin | None):
        self.session, self.run, self.vehicles = session, run, vehicles
        self.request, self.dnn = request, dnn
        self.found: dict[int, Announcement] = {}
        self._token: zenoh.LivelinessToken | None = None

    def __enter__(self) -> JoinedNodes:
        self.found = discover(self.session, self.vehicles, self.request, self.dnn)
        self._token = self.session.liveliness().declare_token(keys.controller(self.run))
        try:
            self._join()
        except BaseException:
            self._token.undeclare()
            raise
        return self

    def _join(self) -> None:
        """Ask every vehicle at once (one node answers its own in turn), then read replies."""
        pending = {
            i: self.session.get(join_key(i), timeout=JOIN_TIMEOUT_S, payload=encode_message(
                JoinRequest(run=self.run, vehicles=self.vehicles,
                            mavlink=self.request.sends_to(i), dnn=self.dnn)))
            for i in range(self.vehicles)}
        errors = []
        for i, replies in pending.items():
            why: str | None = f"vehicle {i} did not answer within {JOIN_TIMEOUT_S:g} s"
            for reply in replies:
                if reply.ok is None:
                    continue
                try:
                    answer = decode_join_reply(reply.ok.payload.to_bytes())
                except NodeProtocolError as exc:
                    why = f"vehicle {i}: {exc}"
                    continue
                why = None if answer.ok else answer.error or f"vehicle {i} refused"
            if why is not None:
                errors.append(why)
        if errors:
            raise UserError("--nodes: " + "; ".join(errors))

    def describe(self) -> list[str]:
        """One line per vehicle flown: what its node announced."""
        return [f"vehicle {i} (sysid {a.sysid}): node at MAVLink {a.mavlink}, "
                f"{', '.join(a.models)}, {a.compute_hz / 1e9:g} Gcycles/s, policy version "
                f"{a.policy_version}" for i, a in sorted(self.found.items())]

    def __exit__(self, *exc: object) -> None:
        if self._token is not None:
            self._token.undeclare()
            self._token = None


def _ids(ids: Iterable[int]) -> str:
    return ", ".join(map(str, ids))


def _which(ids: list[int]) -> str:
    """'vehicle 2 is' or 'vehicles 2, 3 are'."""
    return f"vehicle {ids[0]} is" if len(ids) == 1 else f"vehicles {_ids(ids)} are"


@contextlib.contextmanager
def nodes_without_dnn(mission: Mission, connect: str, credentials: Path | None,
                      request: NodesRequest) -> Iterator[JoinedNodes]:
    """`--nodes` for a run with no DNN tasks: a session of its own, only to find and join
    the vehicles (they learn where to send MAVLink from the join)."""
    from swarmctl.dnn.session import open_bus, run_name
    from vehicles_sim.bus.auth import BusCredentials
    from vehicles_sim.bus.config import client_config

    try:
        auth = BusCredentials.load(credentials) if credentials else None
        config = client_config(connect, auth=auth)
    except (ValueError, OSError) as exc:
        raise UserError(str(exc)) from None
    session = open_bus(config, connect)
    try:
        with JoinedNodes(session, run_name(mission), mission.swarm.vehicles, request,
                         None) as joined:
            yield joined
    finally:
        session.close()
