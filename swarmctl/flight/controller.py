"""Flies a planned swarm mission end to end: connect, upload, start together, follow, land.

The controller owns the order of things and the fate of each vehicle; the wire lives in
`link`, what the ground knows in `state`, the report in `report`. Each vehicle ends in
one `VehicleOutcome` with a reason, so one vehicle that never answers, refuses its mission, hits a
failsafe or goes silent is reported by sysid while the others fly on.

Every target the leader reaches is announced as a `TargetReached` to the hooks given to the
controller (async callables): the DNN stage of the zenoh bus plugs in there.

The controller opens its command link and ground listener through a `transport.Transport`
(real UDP and MAVSDK unless told otherwise) and decides from what they return and hear
alone, so its decisions can be tested on scripted vehicles.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable, Coroutine, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from swarmctl.flight.link import UdpTransport
from swarmctl.flight.outcome import HELD
from swarmctl.flight.preflight import Battery, Expected, problems
from swarmctl.flight.state import Reached, TrackPoint, VehicleState
from swarmctl.flight.tlog import TlogWriter
from swarmctl.flight.transport import CommandLink, GroundListener, LinkError, Transport
from swarmctl.mission.files import Mission
from swarmctl.mission.route import Route
from swarmctl.mission.upload import UploadPlan

if TYPE_CHECKING:
    from swarmctl.dnn.stage import DnnSummary

Status = Literal["completed", "failsafe", "incomplete", "no_answer", "refused", "lost",
                 "timeout", "interrupted", "preflight"]
"""`preflight`: held on the ground because the preflight found something wrong (with this
vehicle, or with another: the swarm flies together or not at all)."""

PREFLIGHT_PARAMS = ("BATT_CAPACITY", "BATT_LOW_MAH")


@dataclass(frozen=True)
class TargetReached:
    """The leader reached target `target_id`: the moment the data collection there begins."""

    target_id: str
    task_gb: float
    """L_q, the data collected at the target."""
    seq: int
    sim_s: float
    """Simulated seconds since the vehicles booted."""
    wall_s: float
    """Wall seconds since the mission started."""
    positions: dict[int, TrackPoint]
    """Last known position of every vehicle in the mission's east/north/up frame."""


TargetHook = Callable[[TargetReached], Coroutine[Any, Any, None]]


@dataclass(frozen=True)
class VehicleOutcome:
    sysid: int
    status: Status
    reason: str | None = None


def vehicle_status(state: VehicleState, outcome: VehicleOutcome | None) -> str:
    """The word the terminal table and the browser view show: the outcome once there is one,
    else `flying` or `waiting`."""
    return outcome.status if outcome else ("flying" if state.started else "waiting")


@dataclass(frozen=True)
class ControllerConfig:
    """Where the vehicles are and how long to wait for them (wall seconds)."""

    vehicle_ports: dict[int, int]
    """sysid -> UDP port the vehicle sends its offboard stream to (we listen there)."""
    gcs_port: int
    host: str = "127.0.0.1"
    connect_timeout_s: float = 10.0
    silence_timeout_s: float = 5.0
    """A flying vehicle heard from for this long is reported lost."""
    flight_timeout_s: float = 600.0
    land_timeout_s: float = 60.0
    """After Ctrl-C: how long to wait for the vehicles sent home to land."""
    telemetry_rate_hz: float = 20.0
    """Position and landed-state rate asked of every vehicle (wall clock)."""
    tlog: Path | None = None
    preflight: Expected | None = None
    """What every vehicle must satisfy before any arms (None: no preflight)."""
    force: bool = False
    """Fly even when the preflight found something wrong (recorded in the report)."""
    signing_key: bytes | None = None
    """MAVLink 2 signing secret: hear only frames correctly signed with it, sign every one sent."""


@dataclass
class FlightRecord:
    """Everything the report is built from."""

    mission: Mission
    route: Route
    plans: list[UploadPlan]
    states: dict[int, VehicleState]
    outcomes: dict[int, VehicleOutcome] = field(default_factory=dict)
    upload_s: dict[int, float] = field(default_factory=dict)
    upload_wall_s: float = 0.0
    """Wall time from the first upload to the last verified read-back, all vehicles."""
    reached: list[Reached] = field(default_factory=list)
    targets: list[TargetReached] = field(default_factory=list)
    start_sim_s: float | None = None
    clock_offsets_s: dict[int, float] = field(default_factory=dict)
    """sysid -> the leader's simulated clock minus this vehicle's, read when the swarm
    starts: vehicles in processes of their own start their clocks apart (seconds of wall,
    minutes of simulated time at a high speed-up), so times of different vehicles are
    compared on the leader's clock."""
    wall_s: float = 0.0
    interrupted: bool = False
    dnn: DnnSummary | None = None
    """The DNN stage's summary (`swarmctl.dnn.stage`), when a run had one."""
    preflight: dict[int, list[str]] | None = None
    """What the preflight found wrong, by sysid (None: no preflight ran)."""
    forced: bool = False
    """Flown despite a failed preflight (`--force`)."""
    signed: bool = False
    """The controller signed what it sent and heard only signed frames (`--signing-key`)."""
    signing_dropped: int = 0
    """Frames the controller dropped: unsigned, signed with another key, or replayed."""

    @property
    def leader(self) -> int:
        return self.plans[0].sysid


Notify = Callable[[str], None]


class Controller:
    """Runs one mission over `config`'s ports; `run()` returns the `FlightRecord`.

    `transport` opens the link and the ground listener (None: `UdpTransport`, the real wire).
    """

    def __init__(self, mission: Mission, route: Route, plans: list[UploadPlan],
                 config: ControllerConfig, hooks: Sequence[TargetHook] = (),
                 notify: Notify | None = None, transport: Transport | None = None):
        self.config = config
        self.transport = transport or UdpTransport()
        self.hooks = list(hooks)
        self.notify = notify or (lambda line: None)
        o = mission.origin
        self.record = FlightRecord(mission, route, plans, {
            p.sysid: VehicleState(p.sysid, (o.lat, o.lon, o.alt_m), p.flown_seqs,
                                  {seq: (e, n) for seq, e, n in p.waypoints})
            for p in plans})
        self._plans = {p.sysid: p for p in plans}
        self._tasks: set[asyncio.Task[None]] = set()
        self._strangers: set[int] = set()
        """Autopilots heard on the ground port that the mission does not fly."""
        self._signers: set[int] = set()
        """The mission's vehicles heard sending signed frames."""
        self._t0 = time.monotonic()

    @property
    def flying(self) -> list[int]:
        """Vehicles started and not yet resolved."""
        return [s for s in self._plans if s not in self.record.outcomes]

    async def run(self, stop: asyncio.Event | None = None) -> FlightRecord:
        """Fly; when `stop` is set (Ctrl-C), send every vehicle home, wait, and return."""
        stop = stop or asyncio.Event()
        cfg = self.config
        tlog = TlogWriter(cfg.tlog) if cfg.tlog else None
        monitor: GroundListener | None = None
        link: CommandLink | None = None
        try:
            monitor = await self.transport.listen(cfg.gcs_port, self._on_message, tlog,
                                                  cfg.host, cfg.signing_key)
            link = await self.transport.connect(cfg.vehicle_ports.values(), cfg.host,
                                                cfg.signing_key)
            await self._prepare(link)
            if self.flying and not stop.is_set():
                await self._start(link)
                await self._follow(stop)
            if stop.is_set():
                await self._go_home(link)
        finally:
            if self._tasks:
                await asyncio.gather(*self._tasks, return_exceptions=True)
            self.record.signed = cfg.signing_key is not None
            self.record.signing_dropped = ((monitor.dropped if monitor is not None else 0)
                                           + (link.dropped() if link is not None else 0))
            if link is not None:
                link.close()
            if monitor is not None:
                monitor.close()
            if tlog is not None:
                tlog.close()
            self.record.wall_s = time.monotonic() - self._t0
        return self.record

    def _resolve(self, sysid: int, status: Status, reason: str | None = None) -> None:
        if sysid not in self.record.outcomes:
            self.record.outcomes[sysid] = VehicleOutcome(sysid, status, reason)
            self.notify(f"vehicle {sysid}: {status}" + (f" ({reason})" if reason else ""))

    async def _prepare(self, link: CommandLink) -> None:
        """Find every vehicle, upload and verify all missions in parallel."""
        cfg = self.config
        found = await link.discover(self._plans, cfg.connect_timeout_s)
        self.notify(f"connected to {len(found)} of {len(self._plans)} vehicles")
        if self._signing_without_key(set(found)):
            return
        await asyncio.gather(*(link.set_rates(s, cfg.telemetry_rate_hz) for s in found))
        if cfg.preflight is not None and not await self._preflight(link, set(found),
                                                                   cfg.preflight):
            return
        for sysid in self._plans:
            if sysid not in found:
                note = self._dropped_note(link, sysid)
                self._resolve(sysid, "no_answer", f"no autopilot heartbeat in "
                              f"{cfg.connect_timeout_s:g} s on udp {cfg.host}:"
                              f"{cfg.vehicle_ports[sysid]}" + (f"; {note}" if note else ""))
        t0 = time.perf_counter()
        await asyncio.gather(*(self._upload(link, s) for s in self.flying))
        self.record.upload_wall_s = time.perf_counter() - t0

    async def _preflight(self, link: CommandLink, found: set[int], expected: Expected) -> bool:
        """Check every vehicle before any uploads or arms; True when the swarm may fly
        (nothing wrong, or `force`), else every vehicle is held with its reasons."""
        await self._hear_state(found)
        read = await asyncio.gather(*(link.read_floats(s, PREFLIGHT_PARAMS) for s in found))
        batteries = {s: None if v is None else Battery.from_params(v)
                     for s, v in zip(found, read, strict=True)}
        wrong = problems(expected, self.record.states, found, batteries, self._strangers)
        for sysid in self._plans:
            if sysid not in found and (note := self._dropped_note(link, sysid)):
                wrong.setdefault(sysid, []).append(note)
        self.record.preflight = wrong
        for sysid, why in sorted(wrong.items()):
            self.notify(f"preflight: vehicle {sysid}: " + "; ".join(why))
        if not wrong:
            self.notify(f"preflight passed for {len(found)} vehicles")
            return True
        if self.config.force:
            self.record.forced = True
            self.notify("preflight failed; flying anyway (--force)")
            return True
        self._hold(wrong)
        return False

    def _hold(self, wrong: dict[int, list[str]]) -> None:
        """Keep every vehicle on the ground, each with its own reasons or `HELD`."""
        for sysid in self._plans:
            self._resolve(sysid, "preflight", "; ".join(wrong.get(sysid, ())) or HELD)

    def _signing_without_key(self, found: set[int]) -> bool:
        """A vehicle that signs drops every unsigned command: with no key, hold the swarm now
        (exit 3) rather than after each command has timed out. `force` cannot help."""
        if self.config.signing_key is not None or not self._signers & found:
            return False
        why = "signs its MAVLink 2 frames, and this run has no signing key (--signing-key)"
        wrong = self.record.preflight = {s: [why] for s in sorted(self._signers & found)}
        for sysid in wrong:
            self.notify(f"preflight: vehicle {sysid}: {why}")
        self._hold(wrong)
        return True

    def _dropped_note(self, link: CommandLink, sysid: int) -> str | None:
        """Why a vehicle may seem silent to a signing run: its frames failed the check."""
        port = self.config.vehicle_ports[sysid]
        dropped = link.dropped(port)
        return (f"{dropped} frames on udp {self.config.host}:{port} dropped: unsigned, signed "
                "with another key, or replayed") if dropped else None

    async def _hear_state(self, sysids: set[int]) -> None:
        """Wait (bounded) until the ground port has heard each vehicle's position, battery
        and GPS, which the vehicles stream at 1 Hz or faster."""
        deadline = time.monotonic() + self.config.connect_timeout_s
        states = self.record.states
        while time.monotonic() < deadline and not all(
                states[s].position is not None and states[s].battery_pct is not None
                and states[s].gps_fix is not None for s in sysids):
            await asyncio.sleep(0.02)

    async def _upload(self, link: CommandLink, sysid: int) -> None:
        plan = self._plans[sysid]
        try:
            self.record.upload_s[sysid] = await link.upload(sysid, plan.items)
        except LinkError as exc:
            self._resolve(sysid, "refused", exc.reason)
            return
        self.notify(f"vehicle {sysid}: {len(plan.items)} items uploaded and read back "
                    f"({self.record.upload_s[sysid] * 1000:.0f} ms)")

    async def _start(self, link: CommandLink) -> None:
        """Arm and start every vehicle at once (one gather), so the formation leaves together."""
        ready = self.flying
        await self._hear_clocks(ready)
        self.record.clock_offsets_s = self._clock_offsets(ready)
        for sysid in ready:
            self.record.states[sysid].started = True
        self._t0 = time.monotonic()
        results = await asyncio.gather(*(self._start_one(link, s) for s in ready),
                                       return_exceptions=True)
        for sysid, result in zip(ready, results, strict=True):
            if isinstance(result, LinkError):
                self._resolve(sysid, "refused", result.reason)
            elif isinstance(result, BaseException):
                raise result
        self.notify(f"started {len(self.flying)} vehicles")

    async def _hear_clocks(self, sysids: list[int]) -> None:
        """Wait (bounded) until the ground port knows each vehicle's clock, offset and rate:
        the report's time 0 is read off the leader's clock when its start is acknowledged,
        and a link that answers before then would leave it undated, or extrapolated at 1x
        (seconds early at a high speed-up)."""
        deadline = time.monotonic() + self.config.connect_timeout_s
        while time.monotonic() < deadline and not all(
                self.record.states[s].clock_known for s in sysids):
            await asyncio.sleep(0.01)

    def _clock_offsets(self, sysids: list[int]) -> dict[int, float]:
        """The leader's clock minus each vehicle's, both read at the same wall instant from
        their least-delayed stamps (0 for a vehicle or leader whose clock is unknown)."""
        wall = time.monotonic()
        lead = self.record.states[self.record.leader].sim_now(wall)
        offsets = {}
        for sysid in sysids:
            own = self.record.states[sysid].sim_now(wall)
            offsets[sysid] = lead - own if lead is not None and own is not None else 0.0
        return offsets

    async def _start_one(self, link: CommandLink, sysid: int) -> None:
        """Start one vehicle; the leader's accepted start is time 0 of the report.

        On a lossy link every acknowledgement may be lost while the vehicle flies: at
        speed-up 100 it can fly the whole mission during MAVSDK's retries, and a late retry
        is then refused. What the vehicle does decides: armed in AUTO, or airborne, is started.
        """
        state = self.record.states[sysid]
        try:
            await link.start(sysid)
            acked_at = state.sim_now(time.monotonic())
        except LinkError as exc:
            if state.took_off_s is None and not (state.armed and state.mode == "AUTO"):
                raise
            self.notify(f"vehicle {sysid}: start not acknowledged ({exc.reason}), but it flies")
            acked_at = None
        if sysid == self.record.leader:
            self.record.start_sim_s = acked_at if acked_at is not None else state.took_off_s

    async def _follow(self, stop: asyncio.Event) -> None:
        """Watch until every started vehicle has landed, gone silent, or time ran out."""
        deadline = time.monotonic() + self.config.flight_timeout_s
        while self.flying and not stop.is_set():
            now = time.monotonic()
            for sysid in self.flying:
                self._check(sysid, now)
            if now >= deadline:
                for sysid in self.flying:
                    self._resolve(sysid, "timeout", f"still flying after "
                                  f"{self.config.flight_timeout_s:g} s wall")
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), 0.1)

    def _check(self, sysid: int, now: float) -> None:
        state = self.record.states[sysid]
        heard = state.last_heard_wall
        if heard is None or now - heard > self.config.silence_timeout_s:
            since = now - (heard if heard is not None else self._t0)
            self._resolve(sysid, "lost", f"no MAVLink for {since:.1f} s, last at item "
                          f"{state.current_seq}")
        elif state.landed_s is not None:
            waited = now - (state.landed_wall or now)
            if not (state.battery_read_after_landing
                    or waited > self.config.silence_timeout_s / 2):
                return
            if state.items_reached == len(state.flown_seqs):
                self._resolve(sysid, "completed")
            elif (not state.progress_read_after_landing
                  and waited <= self.config.silence_timeout_s):
                return  # a lost last MISSION_ITEM_REACHED shows in the next MISSION_CURRENT
            elif state.failsafe is not None:
                self._resolve(sysid, "failsafe", state.failsafe)
            else:
                self._resolve(sysid, "incomplete", f"landed after {state.items_reached} of "
                              f"{len(state.flown_seqs)} items")

    async def _go_home(self, link: CommandLink) -> None:
        """Ctrl-C: every vehicle still flying returns to launch; wait for them to land."""
        self.record.interrupted = True
        airborne = [s for s in self.flying if self.record.states[s].armed]
        for sysid in airborne:
            self.record.states[sysid].rtl_commanded = True
        self.notify(f"interrupted: returning {len(airborne)} vehicles to launch")
        results = await asyncio.gather(*(link.return_to_launch(s) for s in airborne),
                                       return_exceptions=True)
        for result in results:
            if isinstance(result, LinkError):
                self.notify(str(result))
        deadline = time.monotonic() + self.config.land_timeout_s
        while any(self.record.states[s].armed for s in airborne) and time.monotonic() < deadline:
            await asyncio.sleep(0.1)
        for sysid in self.flying:
            state = self.record.states[sysid]
            where = "landed" if not state.armed else "still in the air"
            self._resolve(sysid, "interrupted", f"sent home at item {state.current_seq}, {where}")

    def _on_message(self, msg: mavlink.MAVLink_message, wall: float) -> None:
        state = self.record.states.get(msg.get_srcSystem())
        if msg.get_srcComponent() != mavlink.MAV_COMP_ID_AUTOPILOT1:
            return
        if state is None:
            if msg.get_type() == "HEARTBEAT" and msg.type != mavlink.MAV_TYPE_GCS:
                self._strangers.add(msg.get_srcSystem())
            return
        if msg.get_header().incompat_flags & mavlink.MAVLINK_IFLAG_SIGNED:
            self._signers.add(state.sysid)
        for event in state.feed(msg, wall):
            self.record.reached.append(event)
            if event.sysid == self.record.leader:
                self._target_event(event, wall)

    def _target_event(self, event: Reached, wall: float) -> None:
        target = self._plans[event.sysid].target_at(event.seq)
        if target is None:
            return
        stop = next(s for s in self.record.route.stops if s.id == target)
        positions = {s: p for s, st in self.record.states.items()
                     if (p := st.position) is not None}
        reached = TargetReached(target, stop.task_gb, event.seq, event.sim_s,
                                wall - self._t0, positions)
        self.record.targets.append(reached)
        since = event.sim_s - (self.record.start_sim_s or 0.0)
        self.notify(f"leader reached {target} ({stop.task_gb:g} GB) at t = {since:.1f} s")
        for hook in self.hooks:
            task = asyncio.get_running_loop().create_task(hook(reached))
            self._tasks.add(task)
            task.add_done_callback(self._tasks.discard)
