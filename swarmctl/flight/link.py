"""The ground station's MAVLink link to the swarm: MAVSDK to command, a UDP monitor to listen.

Commanding goes through ONE MAVSDK instance (`mavsdk.asyncio`) for the whole swarm, one
`udpin` connection per vehicle port (14540+i, PX4 SITL's offboard convention), and one
`System` per sysid, so every upload, arm and start is addressed to exactly one sysid. MAVSDK
brings the mission protocol's state machine, retries and ArduPilot/PX4 mode mapping.

Listening goes through `GcsMonitor`, a pymavlink parser on the ground-station port (14550),
where every vehicle also sends. MAVSDK gives no raw packets and no per-message receive
times, and the tlog needs both; reading progress, position and battery from that same
stream makes the report agree with the tlog by construction.

With a MAVLink 2 signing key both sides check what they hear and the commands go out signed:
the monitor verifies with `vehicles_sim.signing`, and MAVSDK, which cannot sign, talks to
each vehicle through a `signing_relay.SigningRelay`.

`UdpTransport` opens both: it is the controller's default `transport.Transport`.
"""

from __future__ import annotations

import asyncio
import functools
import logging
import socket
import time
from collections.abc import Awaitable, Callable, Iterable
from typing import TYPE_CHECKING, Any, TypeVar, cast

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from swarmctl.flight.signing_relay import SigningRelay, Verifier
from swarmctl.flight.tlog import TlogWriter
from swarmctl.flight.transport import LinkError, OnMessage
from swarmctl.mission.items import MissionItem
from swarmctl.mission.upload import mission_difference

if TYPE_CHECKING:
    from mavsdk.asyncio import Mavsdk, System

log = logging.getLogger(__name__)

T = TypeVar("T")
RETRIES = 4
"""Tries of a command or an upload that timed out (a lossy link); refusals are not retried."""
RETRIED = frozenset({"TIMEOUT", "BUSY", "CONNECTION_ERROR", "UNKNOWN", "NO_SYSTEM",
                     "TRANSFER_CANCELLED"})
"""TRANSFER_CANCELLED is the vehicle giving up on items that never arrived (its re-requests
all lost), not a refusal of the mission: the upload is tried again from the start."""
KNOWN_AUTOPILOTS = ("ARDUPILOT", "PX4")


GROUND_RCVBUF = 4 * 1024 * 1024
"""Receive buffer asked for on the ground port (the kernel caps it at net.core.rmem_max):
with 64 vehicle processes about 1 400 messages a second arrive there, and with the default
buffer a busy controller lost tens of thousands of them in one flight (docs/deploy.md)."""


def _result_name(exc: Exception) -> str:
    result = getattr(exc, "result", None)
    return getattr(result, "name", str(result or exc))


def _silence_mavsdk_log() -> None:
    """MAVSDK prints every log line to stderr; send them to `logging` (debug) instead."""
    from mavsdk.logging import log_subscribe

    def handler(level: Any, message: str, file: str | None, line: int) -> bool:
        log.debug("mavsdk %s: %s", getattr(level, "name", level), message)
        return True

    log_subscribe(handler)


class SwarmLink:
    """MAVSDK connections to vehicles that send to `ports`; one `System` per sysid."""

    def __init__(self, mavsdk: Mavsdk):
        self._mavsdk = mavsdk
        self._relays: dict[int, SigningRelay] = {}
        """Vehicle port -> its signing relay (signed runs only)."""
        self.systems: dict[int, System] = {}

    @classmethod
    async def open(cls, ports: Iterable[int], host: str = "127.0.0.1",
                   signing_key: bytes | None = None) -> SwarmLink:
        """Listen on every port; with `signing_key`, through a `SigningRelay` on each (MAVSDK
        cannot sign), so MAVSDK hears only correctly signed frames and sends only signed ones."""
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, MavsdkConnectionError

        _silence_mavsdk_log()
        mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        link = cls(mavsdk)
        for port in dict.fromkeys(ports):
            try:
                if signing_key is None:
                    await mavsdk.add_any_connection(f"udpin://{host}:{port}")
                else:
                    relay = link._relays[port] = await SigningRelay.open(signing_key, host, port)
                    await mavsdk.add_any_connection(relay.mavsdk_url)
            except (OSError, MavsdkConnectionError) as exc:
                link.close()
                raise OSError(f"cannot listen on udp {host}:{port} ({exc})") from None
        return link

    def close(self) -> None:
        self._mavsdk.destroy()
        for relay in self._relays.values():
            relay.close()

    def dropped(self, port: int | None = None) -> int:
        """Frames the signing relay on `port` (None: on every port) dropped as unsigned,
        signed with another key or replayed (0 without a key: nothing is checked)."""
        relays = self._relays.values() if port is None else [self._relays.get(port)]
        return sum(r.dropped for r in relays if r is not None)

    async def discover(self, sysids: Iterable[int], timeout_s: float) -> dict[int, System]:
        """Wait until every sysid is known as an ArduPilot or PX4 autopilot, or time out.

        The autopilot type matters: until MAVSDK has it, it maps flight modes as for a
        generic autopilot, and a "start mission" would set the wrong custom mode.
        """
        wanted = set(sysids)
        deadline = time.monotonic() + timeout_s
        while True:
            for system in await self._mavsdk.get_systems():
                sysid = await system.get_system_id()
                ap = await system.autopilot_type()
                if sysid in wanted and getattr(ap, "name", "") in KNOWN_AUTOPILOTS:
                    self.systems[sysid] = system
            if wanted <= set(self.systems) or time.monotonic() >= deadline:
                return {s: self.systems[s] for s in wanted if s in self.systems}
            await asyncio.sleep(0.05)

    def _system(self, sysid: int) -> System:
        if sysid not in self.systems:
            raise LinkError(sysid, "not connected")
        return self.systems[sysid]

    async def upload(self, sysid: int, items: tuple[MissionItem, ...]) -> float:
        """Upload to `sysid`, download it back and compare; the seconds it took.

        Raises LinkError when the vehicle refuses or the read-back differs: a mission that
        is not exactly the one planned is never started.
        """
        from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
        from mavsdk.plugins.mission_raw import MissionRawError

        plugin = MissionRawAsync(self._system(sysid))
        wire = [_to_mavsdk(it) for it in items]
        t0 = time.perf_counter()
        try:
            await _retry(sysid, lambda: plugin.upload_mission(wire), MissionRawError)
            downloaded = await _retry(sysid, plugin.download_mission, MissionRawError)
        except MissionRawError as exc:
            raise LinkError(sysid, f"mission refused ({_result_name(exc)})") from None
        elapsed = time.perf_counter() - t0
        difference = mission_difference(items, [_from_mavsdk(it) for it in downloaded])
        if difference is not None:
            raise LinkError(sysid, f"mission read back differs: {difference}")
        return elapsed

    async def start(self, sysid: int) -> None:
        """Arm and start the uploaded mission (the vehicle takes off on its first item)."""
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
        from mavsdk.plugins.action import ActionError
        from mavsdk.plugins.mission_raw import MissionRawError

        system = self._system(sysid)
        action, missions = ActionAsync(system), MissionRawAsync(system)
        try:
            await _retry(sysid, action.arm, ActionError)
        except ActionError as exc:
            raise LinkError(sysid, f"arming refused ({_result_name(exc)})") from None
        try:
            await _retry(sysid, missions.start_mission, MissionRawError)
        except MissionRawError as exc:
            raise LinkError(sysid, f"mission start refused ({_result_name(exc)})") from None

    async def return_to_launch(self, sysid: int) -> None:
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.plugins.action import ActionError

        try:
            await _retry(sysid, ActionAsync(self._system(sysid)).return_to_launch, ActionError)
        except ActionError as exc:
            raise LinkError(sysid, f"return to launch refused ({_result_name(exc)})") from None

    async def read_floats(self, sysid: int, names: tuple[str, ...]) -> dict[str, float] | None:
        """Float parameters of `sysid` by name, or None when one could not be read."""
        from mavsdk.asyncio.plugins.param import ParamAsync
        from mavsdk.plugins.param import ParamError

        param = ParamAsync(self._system(sysid))
        try:
            return {name: await _retry(sysid, functools.partial(param.get_param_float, name),
                                       ParamError) for name in names}
        except ParamError as exc:
            log.warning("vehicle %d: parameters %s not read (%s)", sysid, names,
                        _result_name(exc))
            return None

    async def set_rates(self, sysid: int, rate_hz: float) -> None:
        """GLOBAL_POSITION_INT at `rate_hz` (wall clock): it dates the track and the landing.

        At speed-up 100 a 1 Hz stream dates a landing to within 100 simulated seconds, a
        20 Hz one to within 5.
        """
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
        from mavsdk.plugins.telemetry import TelemetryError

        telemetry = TelemetryAsync(self._system(sysid))
        try:
            await _retry(sysid, lambda: telemetry.set_rate_position(rate_hz), TelemetryError)
        except TelemetryError as exc:
            log.warning("vehicle %d: position rate not set (%s)", sysid, _result_name(exc))


async def _retry(sysid: int, call: Callable[[], Awaitable[T]],
                 error: type[Exception]) -> T:
    """Await `call()`, again when it failed for a reason a lossy link explains."""
    for attempt in range(1, RETRIES + 1):
        try:
            return await call()
        except error as exc:
            if _result_name(exc) not in RETRIED or attempt == RETRIES:
                raise
            log.info("vehicle %d: %s, retrying (%d/%d)", sysid, _result_name(exc), attempt,
                     RETRIES)
    raise AssertionError("unreachable")


def _to_mavsdk(it: MissionItem) -> Any:
    from mavsdk.plugins.mission_raw import MissionItem as RawItem

    return RawItem(it.seq, it.frame, it.command, it.current, it.autocontinue, it.param1,
                   it.param2, it.param3, it.param4, it.x, it.y, it.z, it.mission_type)


def _from_mavsdk(raw: Any) -> MissionItem:
    return MissionItem(seq=raw.seq, command=raw.command, x=raw.x, y=raw.y, z=raw.z,
                       frame=raw.frame, current=raw.current, autocontinue=raw.autocontinue,
                       param1=raw.param1, param2=raw.param2, param3=raw.param3,
                       param4=raw.param4, mission_type=raw.mission_type)


class GcsMonitor(asyncio.DatagramProtocol):
    """Parses everything arriving on the ground-station port; logs each packet to the tlog.

    With a signing key only frames correctly signed with it, and fresh, get through (the
    rest are counted in `dropped`); the monitor sends nothing, so it has nothing to sign.
    """

    def __init__(self, on_message: OnMessage, tlog: TlogWriter | None = None,
                 signing_key: bytes | None = None, where: str = "ground port"):
        self._on_message = on_message
        self._tlog = tlog
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._verifier = None if signing_key is None else Verifier(signing_key, where)
        self.transport: asyncio.DatagramTransport | None = None

    @property
    def dropped(self) -> int:
        """Frames dropped as unsigned, signed with another key or replayed."""
        return self._verifier.dropped if self._verifier is not None else 0

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        wall = time.monotonic()
        if self._verifier is not None:
            messages = self._verifier.messages(data, addr)
        else:
            try:
                messages = self._parser.parse_buffer(data) or []
            except mavlink.MAVError:
                return
        for msg in messages:
            if msg.get_type() == "BAD_DATA":
                continue
            if self._tlog is not None:
                self._tlog.write(bytes(msg.get_msgbuf()))
            self._on_message(msg, wall)

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()


class UdpTransport:
    """The real wire, the controller's default `Transport`: a `GcsMonitor` bound to the
    ground port, and one MAVSDK `SwarmLink` listening on every vehicle port."""

    async def listen(self, port: int, on_message: OnMessage, tlog: TlogWriter | None,
                     host: str, signing_key: bytes | None) -> GcsMonitor:
        """Bind the ground-station port and start parsing; OSError if it is taken. The
        socket asks for a `GROUND_RCVBUF` receive buffer, since every vehicle's telemetry
        lands on this one port (docs/deploy.md)."""
        loop = asyncio.get_running_loop()
        sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET,
                             socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, GROUND_RCVBUF)
            sock.bind((host, port))
        except OSError:
            sock.close()
            raise
        _, monitor = await loop.create_datagram_endpoint(
            lambda: GcsMonitor(on_message, tlog, signing_key, f"ground port udp {host}:{port}"),
            sock=sock)
        return monitor

    async def connect(self, ports: Iterable[int], host: str,
                      signing_key: bytes | None) -> SwarmLink:
        return await SwarmLink.open(ports, host, signing_key)
