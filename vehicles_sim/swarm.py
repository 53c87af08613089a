"""Many simulated vehicles on one asyncio loop: the Python API and the runners' engine.

One loop serves every socket and one ticker steps every vehicle, so 100 vehicles cost no
threads of their own. `Swarm.start()` runs the loop on a background thread for callers that
are not asyncio programs (the controller, tests); `Swarm.serve()` runs it on the caller's
loop (the CLI).
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from vehicles_sim.clock import SimClock
from vehicles_sim.endpoint import MavlinkVehicle
from vehicles_sim.faults import FaultSpec
from vehicles_sim.geodesy import LocalFrame
from vehicles_sim.mission import DEFAULT_CAPACITY
from vehicles_sim.mission_transfer import REQUEST_TIMEOUT_S
from vehicles_sim.params import Params
from vehicles_sim.vehicle import VehicleModel

DEFAULT_HOME = (47.397742, 8.545594, 488.0)
"""PX4 SITL's default home (Zurich), lat, lon, alt AMSL."""

OFFBOARD_BASE_PORT = 14540
GCS_PORT = 14550
LISTEN_BASE_PORT = 14580
"""Vehicle i sends to 14540+i and 14550 and listens on 14580+i, as PX4 SITL does."""
MAX_SYSID = 250
"""MAVLink system ids are one byte; 251-255 are left to ground stations and companions."""

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SwarmConfig:
    """Everything that places and wires the vehicles; ports of 0/None mean "pick"/"off"."""

    vehicles: int = 1
    speedup: float = 1.0
    home: tuple[float, float, float] = DEFAULT_HOME
    spacing_m: float = 5.0
    first_index: int = 0
    """Index of the first vehicle here: one-vehicle processes of a larger swarm set it."""
    offboard_base_port: int | None = OFFBOARD_BASE_PORT
    gcs_port: int | None = GCS_PORT
    listen_base_port: int = LISTEN_BASE_PORT
    """0 binds each vehicle to a free port (tests); read them from `Swarm.addresses`."""
    host: str = "127.0.0.1"
    """Where the vehicles send (the offboard and ground-station ports)."""
    bind_host: str | None = None
    """Where the vehicles listen; None: `host`. A vehicle on another machine than its
    ground station listens on its own address and sends to the ground's."""
    params: dict[str, float] = field(default_factory=dict)
    rates_hz: dict[int, float] = field(default_factory=dict)
    faults: FaultSpec | None = None
    capacity: int = DEFAULT_CAPACITY
    request_timeout_s: float = REQUEST_TIMEOUT_S
    tick_s: float = 0.025
    signing_key: bytes | None = None
    """MAVLink 2 signing secret (32 bytes): every vehicle signs and takes only signed frames."""
    params_dir: Path | None = None
    """Where each vehicle stores its parameters (`param_file`); None: nowhere."""

    def destinations(self, index: int) -> list[tuple[str, int]]:
        """Where vehicle `index` sends everything: its offboard port and the ground port."""
        out = []
        if self.offboard_base_port is not None:
            out.append((self.host, self.offboard_base_port + index))
        if self.gcs_port is not None:
            out.append((self.host, self.gcs_port))
        return out


def param_file(params_dir: Path, sysid: int) -> Path:
    """Vehicle `sysid`'s parameter file in `params_dir` (MAVProxy's `param load` reads it)."""
    return params_dir / f"vehicle{sysid}.parm"


def stored_params(store: Path | None, cfg: SwarmConfig) -> Params:
    """The values stored in `store` (when it exists), then the configuration's own: a
    parameter given at start-up wins over the stored one, and is stored at the next save."""
    params = Params()
    if store is not None and store.exists():
        for line in params.load(store):
            log.warning("%s: skipped '%s' (unknown name or value out of range)", store, line)
    for name, value in cfg.params.items():
        if not params.set(name, value):
            raise ValueError(f"bad parameter {name}={value}")
    return params


def _returning(vehicle: MavlinkVehicle) -> Callable[[], MavlinkVehicle]:
    """The protocol factory `create_datagram_endpoint` wants, for one existing vehicle."""
    return lambda: vehicle


@dataclass(frozen=True)
class VehicleReport:
    """What a run report needs from one vehicle, read at one instant."""

    sysid: int
    mode: str
    armed: bool
    landed: bool
    lat: float
    lon: float
    alt_rel_m: float
    distance_m: float
    energy_j: float
    battery_pct: float
    mission_seq: int
    mission_state: str
    failsafe: str | None
    sim_time_s: float


class Swarm:
    """Vehicles i = first_index ... with sysid i+1, homed `spacing_m * i` east of `home`."""

    def __init__(self, config: SwarmConfig):
        if config.vehicles < 1:
            raise ValueError("a swarm needs at least one vehicle")
        if config.first_index < 0 or config.first_index + config.vehicles > MAX_SYSID:
            raise ValueError(f"system ids run from 1 to {MAX_SYSID}: at most {MAX_SYSID} vehicles")
        Params(config.params)
        self.config = config
        self.clock = SimClock(config.speedup)
        self.vehicles: list[MavlinkVehicle] = []
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._stop: asyncio.Event | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None

    @property
    def addresses(self) -> list[tuple[str, int]]:
        """The UDP address each vehicle listens on, in sysid order."""
        return [v.address for v in self.vehicles if v.address is not None]

    def start(self, timeout_s: float = 10.0) -> Swarm:
        """Run the swarm on a background thread; return once every socket is bound."""
        self._thread = threading.Thread(target=self._run_thread, name="vehicles_sim",
                                        daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            raise TimeoutError("vehicles did not start")
        if self._error is not None:
            raise self._error
        return self

    def stop(self, timeout_s: float = 10.0) -> None:
        """Close every socket and end the background thread; a second call does nothing."""
        if self._loop is not None and self._stop is not None and not self._loop.is_closed():
            self._loop.call_soon_threadsafe(self._stop.set)
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None

    def __enter__(self) -> Swarm:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def set_destinations(self, index: int, destinations: list[tuple[str, int]],
                         timeout_s: float = 10.0) -> None:
        """From now on vehicle `index` sends to `destinations` (and to whoever talks to it):
        a controller that joins a vehicle already running tells it where it listens."""
        if self._loop is None or self._thread is None:
            raise RuntimeError("set_destinations needs a swarm started with start()")
        vehicle = self.vehicles[index - self.config.first_index]

        async def assign() -> None:
            vehicle.destinations = list(destinations)

        asyncio.run_coroutine_threadsafe(assign(), self._loop).result(timeout_s)

    def reports(self) -> list[VehicleReport]:
        """A consistent snapshot of every vehicle (taken on the swarm's loop when it runs)."""
        if self._loop is not None and self._thread is not None:
            future = asyncio.run_coroutine_threadsafe(self._reports(), self._loop)
            return future.result(timeout=10.0)
        return [report(v.model, v.sysid) for v in self.vehicles]

    async def serve(self, stop: asyncio.Event | None = None,
                    on_ready: Callable[[], None] | None = None) -> None:
        """Run on the current loop until `stop` is set (forever when None)."""
        self._loop = asyncio.get_running_loop()
        self._stop = stop or asyncio.Event()
        transports: list[asyncio.BaseTransport] = []
        ticker = None
        try:
            await self._open(self._loop, transports)
            self._ready.set()
            if on_ready is not None:
                on_ready()
            ticker = asyncio.create_task(self._tick_forever())
            await self._stop.wait()
        finally:
            if ticker is not None:
                ticker.cancel()
            for transport in transports:
                transport.close()
            await asyncio.sleep(0)

    def thread_cpu_s(self) -> float:
        """CPU seconds the swarm's own loop thread has used (benchmarks read it)."""
        if self._loop is None or self._thread is None:
            raise RuntimeError("thread_cpu_s needs a swarm started with start()")
        return asyncio.run_coroutine_threadsafe(self._thread_cpu(), self._loop).result(10.0)

    async def _thread_cpu(self) -> float:
        return time.thread_time()

    async def _reports(self) -> list[VehicleReport]:
        return [report(v.model, v.sysid) for v in self.vehicles]

    def _run_thread(self) -> None:
        try:
            asyncio.run(self.serve())
        except BaseException as exc:  # reported to start(), which re-raises it
            self._error = exc
            self._ready.set()

    async def _open(self, loop: asyncio.AbstractEventLoop,
                    transports: list[asyncio.BaseTransport]) -> None:
        """Bind one socket per vehicle, appending each to `transports` as it opens."""
        cfg = self.config
        home = LocalFrame(*cfg.home)
        for i in range(cfg.first_index, cfg.first_index + cfg.vehicles):
            destinations = cfg.destinations(i)
            store = param_file(cfg.params_dir, i + 1) if cfg.params_dir else None
            model = VehicleModel(home.offset(cfg.spacing_m * i, 0.0), stored_params(store, cfg))
            vehicle = MavlinkVehicle(i + 1, model, self.clock, destinations, cfg.faults,
                                     cfg.rates_hz, cfg.capacity, cfg.request_timeout_s,
                                     cfg.signing_key, store)
            port = cfg.listen_base_port + i if cfg.listen_base_port else 0
            transport, _ = await loop.create_datagram_endpoint(
                _returning(vehicle), local_addr=(cfg.bind_host or cfg.host, port))
            transports.append(transport)
            self.vehicles.append(vehicle)

    async def _tick_forever(self) -> None:
        period = self.config.tick_s
        loop = asyncio.get_running_loop()
        next_tick = loop.time()
        failures: dict[int, int] = {}
        while True:
            wall = self.clock.wall()
            for vehicle in self.vehicles:
                try:
                    vehicle.tick(wall)
                except Exception:  # one vehicle's fault never stops the others' ticks
                    count = failures[vehicle.sysid] = failures.get(vehicle.sysid, 0) + 1
                    if count in (1, 10, 100) or count % 1000 == 0:
                        log.exception("vehicle %d: tick failed (%d times)", vehicle.sysid,
                                      count)
            next_tick += period
            delay = next_tick - loop.time()
            if delay < 0:
                next_tick = loop.time()
                delay = 0
            await asyncio.sleep(delay)


def report(model: VehicleModel, sysid: int) -> VehicleReport:
    lat, lon, _ = model.frame.to_geodetic(*model.position)
    return VehicleReport(
        sysid=sysid, mode=model.mode.name, armed=model.armed, landed=model.landed, lat=lat,
        lon=lon, alt_rel_m=model.position[2], distance_m=model.distance_m,
        energy_j=model.energy_j, battery_pct=model.battery.remaining_pct,
        mission_seq=model.current_seq, mission_state=model.mission_state.name,
        failsafe=model.failsafe, sim_time_s=model.sim_time)
