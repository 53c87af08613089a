"""`swarmctl node`: vehicles that wait on a zenoh router for a controller to fly them.

One process serves several vehicles. Each has its MAVLink endpoint (vehicles with
consecutive ids share one simulated swarm, one asyncio loop), its own client session of the
router and an announcement token (`vehicles_sim.bus.nodes`); the DNN models are built once
and shared. A controller joins a vehicle to its run with a query: from then on the vehicle
runs that run's compute node and policy agent (`VehicleCompute`, as a vehicle process of
`swarmctl run --processes` does) and sends MAVLink to the ports the controller named, until
the controller's liveliness token goes. Joins and leaves are handled on one control thread,
in order, so no two of them race over a vehicle.
"""

from __future__ import annotations

import functools
import logging
import queue
import threading
from dataclasses import dataclass, field
from typing import Literal

import zenoh

from policies.env.assignment import LEADER
from policies.models import SplitModel, build_model
from policies.system_model import SystemConfig
from vehicles_sim.bus import keys, nodes
from vehicles_sim.bus.auth import BusCredentials
from vehicles_sim.bus.config import client_config
from vehicles_sim.bus.session import LoggedCallback, open_session
from vehicles_sim.compute.vehicle_compute import BUILTIN_VERSION, DnnSpec, VehicleCompute
from vehicles_sim.swarm import DEFAULT_HOME, Swarm, SwarmConfig

log = logging.getLogger(__name__)

Address = tuple[str, int]
CONTROLLER_LOOKUP_S = 2.0
"""How long a join waits to see the controller's token, which it declared before asking."""


@dataclass(frozen=True)
class NodeConfig:
    ids: tuple[int, ...]
    router: str
    """The router's endpoint, `tcp/HOST:PORT`."""
    listen: Address = ("127.0.0.1", 14580)
    """Vehicle i listens on (host, port + i); port 0: the OS picks, the token says which."""
    gcs: Address | None = ("127.0.0.1", 14550)
    """A ground station every vehicle always sends to (controllers add their own ports)."""
    speedup: float = 50.0
    home: tuple[float, float, float] = DEFAULT_HOME
    params: dict[str, float] = field(default_factory=dict)
    signing_key: bytes | None = None
    credentials: BusCredentials | None = None
    policy_key: bytes | None = None
    models: tuple[tuple[str, int], ...] = (("yolov5s", 320),)
    compute_hz: float = SystemConfig().compute_hz


@dataclass
class _Vehicle:
    index: int
    swarm: Swarm
    session: zenoh.Session
    token: zenoh.LivelinessToken | None = None
    run: str | None = None
    compute: VehicleCompute | None = None


_Event = tuple[Literal["join"], _Vehicle, zenoh.Query] | tuple[Literal["leave"], str]
"""What the control thread serves: a vehicle's join query, or a run whose controller left."""


class NodeHost:
    """The vehicles of one `swarmctl node` process; `close` stops everything it started."""

    def __init__(self, config: NodeConfig):
        self.config = config
        self._events: queue.Queue[_Event | None] = queue.Queue()
        self._swarms: list[Swarm] = []
        self._vehicles: dict[int, _Vehicle] = {}
        self._queryables: list[zenoh.Queryable[None]] = []
        self._watches: dict[str, zenoh.Subscriber[None]] = {}
        """Run -> the subscriber that tells when its controller's token goes."""
        self._control = threading.Thread(target=self._serve, name="node-control", daemon=True)
        self.models: dict[str, SplitModel] = {
            nodes.model_tag(name, size): build_model(name, size) for name, size in config.models}

    def start(self) -> NodeHost:
        """Bind every vehicle's MAVLink port, join the router, announce; raises on failure
        (having closed what it opened)."""
        try:
            self._start()
        except BaseException:
            self.close()
            raise
        return self

    def _start(self) -> None:
        c = self.config
        host, port = c.listen
        gcs_host, gcs_port = c.gcs or (host, None)
        for block in nodes.id_blocks(c.ids):
            swarm = Swarm(SwarmConfig(
                vehicles=len(block), first_index=block.start, speedup=c.speedup, home=c.home,
                offboard_base_port=None, gcs_port=gcs_port, host=gcs_host, bind_host=host,
                listen_base_port=port, params=c.params, signing_key=c.signing_key))
            self._swarms.append(swarm)
            swarm.start()
            for index in block:
                session = open_session(client_config(c.router, auth=c.credentials))
                self._vehicles[index] = _Vehicle(index, swarm, session)
        self._control.start()
        for v in self._vehicles.values():  # the join key is served before it is announced
            self._queryables.append(v.session.declare_queryable(
                nodes.join_key(v.index), LoggedCallback(
                    functools.partial(self._on_join, v), nodes.join_key(v.index))))
            self._announce(v)

    def announcement(self, v: _Vehicle) -> nodes.Announcement:
        vehicle = v.swarm.vehicles[v.index - v.swarm.config.first_index]
        assert vehicle.address is not None
        return nodes.Announcement(
            vehicle=v.index, sysid=vehicle.sysid, mavlink=nodes.format_address(*vehicle.address),
            compute_hz=self.config.compute_hz, models=tuple(self.models),
            policy_version=v.compute.slot.version if v.compute else BUILTIN_VERSION,
            speedup=self.config.speedup, run=v.run)

    def announcements(self) -> list[nodes.Announcement]:
        return [self.announcement(v) for v in self._vehicles.values()]

    def _announce(self, v: _Vehicle) -> None:
        """(Re)declare v's token with what it is now; the old one goes first."""
        if v.token is not None:
            v.token.undeclare()
        v.token = v.session.liveliness().declare_token(nodes.announcement_key(self.announcement(v)))

    def _on_join(self, v: _Vehicle, query: zenoh.Query) -> None:
        self._events.put(("join", v, query))

    def _serve(self) -> None:
        while (event := self._events.get()) is not None:
            try:
                if event[0] == "join":
                    self._answer(event[1], event[2])
                else:
                    self._leave(event[1])
            except Exception:
                log.exception("node: %s failed", event[0])

    def _answer(self, v: _Vehicle, query: zenoh.Query) -> None:
        """Join v to the query's run and say so, or why not; leaving `with query` ends the
        query at once (the run waits for that), not when the object is collected."""
        with query:
            try:
                request = nodes.decode_join_request(query.payload.to_bytes() if query.payload
                                                    else b"")
                error = self._join(v, request)
            except nodes.NodeProtocolError as exc:
                error = str(exc)
            except Exception as exc:  # the run is told too, not left waiting for a reply
                log.exception("vehicle %d: join failed", v.index)
                error = f"vehicle {v.index} could not join: {exc}"
            if error is not None:
                log.warning("vehicle %d: join refused: %s", v.index, error)
            query.reply(nodes.join_key(v.index), nodes.encode_message(
                nodes.JoinReply(ok=error is None, error=error)))

    def _join(self, v: _Vehicle, request: nodes.JoinRequest) -> str | None:
        """Serve `request`'s run; the reason when v cannot."""
        if v.run == request.run:
            return None
        if v.run is not None:
            return f"vehicle {v.index} is flying run {v.run}"
        if v.index >= request.vehicles:
            return f"vehicle {v.index} is not in a swarm of {request.vehicles}"
        dnn = request.dnn
        tag = nodes.model_tag(dnn.model, dnn.input_size) if dnn else None
        if tag is not None and tag not in self.models:
            return f"vehicle {v.index} holds {', '.join(self.models)}, not {tag}"
        if not self._watch(v.session, request.run):
            return f"the controller of run {request.run} is not on the bus"
        if dnn is not None and tag is not None:
            spec = DnnSpec(request.run, request.vehicles, dnn.model, dnn.input_size)
            v.compute = VehicleCompute(v.session, spec, v.index, {dnn.model: self.models[tag]},
                                       self.config.policy_key, policy_agent=v.index != LEADER)
        sends_to = [nodes.parse_address(a, "mavlink") for a in request.mavlink]
        v.swarm.set_destinations(v.index, v.swarm.config.destinations(v.index) + sends_to)
        v.run = request.run
        self._announce(v)
        log.info("vehicle %d: joined run %s, sending MAVLink to %s", v.index, v.run,
                 ", ".join(request.mavlink))
        return None

    def _watch(self, session: zenoh.Session, run: str) -> bool:
        """Leave `run` when its controller's token goes; False if it is not there now."""
        if run in self._watches:
            return True
        key = keys.controller(run)

        def on_token(sample: zenoh.Sample) -> None:
            if sample.kind == zenoh.SampleKind.DELETE:
                self._events.put(("leave", run))

        # Subscribed before looking, so a controller that goes in between is still noticed.
        watch = session.liveliness().declare_subscriber(key, LoggedCallback(on_token, key))
        if not any(r.ok is not None for r in
                   session.liveliness().get(key, timeout=CONTROLLER_LOOKUP_S)):
            watch.undeclare()
            return False
        self._watches[run] = watch
        return True

    def _leave(self, run: str) -> None:
        """Every vehicle of `run` stops its compute and sends only where it did before."""
        watch = self._watches.pop(run, None)
        if watch is not None:
            watch.undeclare()
        for v in self._vehicles.values():
            if v.run != run:
                continue
            if v.compute is not None:
                v.compute.close()
                v.compute = None
            v.swarm.set_destinations(v.index, v.swarm.config.destinations(v.index))
            v.run = None
            self._announce(v)
            log.info("vehicle %d: left run %s", v.index, run)

    def close(self) -> None:
        """Stop the control thread, then every compute worker (none may run torch while the
        process exits), the bus, the MAVLink endpoints."""
        if self._control.is_alive():
            self._events.put(None)
            self._control.join()
        for v in self._vehicles.values():
            if v.compute is not None:
                v.compute.close()
                v.compute = None
        for watch in self._watches.values():
            watch.undeclare()
        for queryable in self._queryables:
            queryable.undeclare()
        while not self._events.empty():  # joins that came too late, dropped while the bus is up
            self._events.get_nowait()
        for v in self._vehicles.values():
            if v.token is not None:
                v.token.undeclare()
            v.session.close()
        for swarm in self._swarms:
            swarm.stop()
