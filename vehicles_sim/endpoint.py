"""One vehicle's MAVLink 2 autopilot endpoint: the I/O edge around `VehicleModel`.

An asyncio datagram protocol on one UDP socket. It sends everything to its fixed
destinations (the offboard port 14540+i and the ground-station port 14550 by default) and to
every address that has talked to it, so a client answers from wherever it is. Errors from
ports nobody listens on (ECONNREFUSED) are ignored: a vehicle flies on with no one watching.

Each sender address has a parser of its own, so bytes from one socket (a stray 0xFD starts
a frame that swallows what follows) cannot eat another client's frames. Messages for
another system or another component are not for this autopilot. A handler that raises is
logged and answered with MAV_RESULT_FAILED; the vehicle and the socket go on.
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections import OrderedDict
from pathlib import Path
from typing import cast

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicles_sim import setpoints, telemetry
from vehicles_sim.clock import SimClock
from vehicles_sim.commands import CommandArgs, as_index, flight_command
from vehicles_sim.faults import Faults, FaultSpec
from vehicles_sim.mission import DEFAULT_CAPACITY
from vehicles_sim.mission_transfer import REQUEST_TIMEOUT_S, MissionServer
from vehicles_sim.modes import parse_mode
from vehicles_sim.protocol_version import MSG_ID as PROTOCOL_VERSION_ID
from vehicles_sim.protocol_version import protocol_version
from vehicles_sim.signing import SignedParser, SigningState, now_stamp
from vehicles_sim.vehicle import Event, VehicleModel

Address = tuple[str, int]

COMPONENT_ID = mavlink.MAV_COMP_ID_AUTOPILOT1
PEER_TTL_S = 30.0
"""A client that has been silent this long (wall seconds) gets no more messages."""
MAX_PARSERS = 64
"""Sender addresses whose partial frames are kept; the least recently heard is dropped."""

log = logging.getLogger(__name__)

ON_DEMAND: dict[int, telemetry.Builder] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: telemetry.heartbeat,
    **{msg_id: builder for msg_id, (builder, _) in telemetry.STREAMS.items()},
    PROTOCOL_VERSION_ID: lambda _: protocol_version(),
}
"""Messages a client may ask for with MAV_CMD_REQUEST_MESSAGE (AUTOPILOT_VERSION too)."""


class MavlinkVehicle(asyncio.DatagramProtocol):
    """The autopilot of vehicle `sysid`: heartbeat, missions, commands, params, telemetry."""

    def __init__(
        self,
        sysid: int,
        model: VehicleModel,
        clock: SimClock,
        destinations: list[Address],
        faults: FaultSpec | None = None,
        rates_hz: dict[int, float] | None = None,
        capacity: int = DEFAULT_CAPACITY,
        request_timeout_s: float = REQUEST_TIMEOUT_S,
        signing_key: bytes | None = None,
        param_file: Path | None = None,
    ):
        self.sysid = sysid
        self.param_file = param_file
        """Where the parameters are stored (None: nowhere, they last as long as the process)."""
        self.model = model
        self.clock = clock
        self.destinations = list(destinations)
        self.peers: dict[Address, float] = {}
        self.streams = telemetry.StreamSchedule(rates_hz)
        self.missions = MissionServer(
            self.send, lambda: self.model.mission, self.model.replace_mission, capacity,
            request_timeout_s, fence=(lambda: self.model.fence_items, self.model.replace_fence),
            rally=(lambda: self.model.rally_items, self.model.replace_rally))
        self.address: Address | None = None
        self._faults = Faults(faults, sysid) if faults else None
        self._mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=COMPONENT_ID)
        self._parsers: OrderedDict[Address, mavlink.MAVLink] = OrderedDict()
        self.signing: SigningState | None = None
        if signing_key is not None:
            self._sign_with(signing_key)
        self._transport: asyncio.DatagramTransport | None = None
        self._next_heartbeat = 0.0
        self._last_gcs: float | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self._transport = cast(asyncio.DatagramTransport, transport)
        self.address = transport.get_extra_info("sockname")[:2]

    def connection_lost(self, exc: Exception | None) -> None:
        self._transport = None

    def error_received(self, exc: Exception) -> None:
        """ECONNREFUSED from a destination with no listener: expected, nothing to do."""

    def datagram_received(self, data: bytes, addr: Address) -> None:
        delay = self._faults.inbound() if self._faults else 0.0
        if delay is None:
            return
        if delay > 0:
            asyncio.get_running_loop().call_later(delay, self._receive, data, addr)
        else:
            self._receive(data, addr)

    def send(self, msg: mavlink.MAVLink_message) -> None:
        """Pack once, send to every destination and live peer (through the fault model)."""
        if self._transport is None:
            return
        if self.signing is not None:  # never behind the clock, never behind what we heard
            self._mav.signing.timestamp = max(self._mav.signing.timestamp, now_stamp(),
                                              self.signing.timestamp)
        data = msg.pack(self._mav)
        targets = dict.fromkeys(self.destinations)
        targets.update(dict.fromkeys(self.peers))
        for addr in targets:
            delay = self._faults.outbound() if self._faults else 0.0
            if delay is None:
                continue
            if delay > 0:
                asyncio.get_running_loop().call_later(delay, self._sendto, data, addr)
            else:
                self._sendto(data, addr)

    def tick(self, wall: float) -> None:
        """Fly to now, report what happened, re-request missing items, stream telemetry."""
        self._advance(wall)
        self.missions.tick(wall)
        self._check_gcs(wall)
        if wall >= self._next_heartbeat:
            self._next_heartbeat = max(self._next_heartbeat + 1.0, wall)
            self.send(telemetry.heartbeat(self.model))
        for msg_id in self.streams.due(wall):
            msg = telemetry.STREAMS[msg_id][0](self.model)
            if msg is not None:  # FENCE_STATUS only while a fence is on
                self.send(msg)
        self._expire_peers(wall)

    def _sendto(self, data: bytes, addr: Address) -> None:
        if self._transport is not None:
            self._transport.sendto(data, addr)

    def _parser(self, addr: Address) -> mavlink.MAVLink:
        """`addr`'s own parser (a new one for a new sender)."""
        parser = self._parsers.pop(addr, None)
        if parser is None:
            if self.signing is not None:
                parser = SignedParser(self.signing)
            else:
                parser = mavlink.MAVLink(None)
                parser.robust_parsing = True
            if len(self._parsers) >= MAX_PARSERS:
                self._parsers.popitem(last=False)
        self._parsers[addr] = parser
        return parser

    def _receive(self, data: bytes, addr: Address) -> None:
        try:
            messages = self._parser(addr).parse_buffer(data) or []
        except mavlink.MAVError:
            del self._parsers[addr]  # only this sender's partial frame is lost
            return
        wall = self.clock.wall()
        self._advance(wall)
        for msg in messages:
            if msg.get_type() == "BAD_DATA":
                continue
            self.peers[addr] = wall
            if getattr(msg, "target_system", 0) not in (0, self.sysid):
                continue
            if getattr(msg, "target_component", 0) not in (0, COMPONENT_ID):
                continue
            try:
                self._dispatch(msg, wall)
            except Exception:
                log.exception("vehicle %d: %s from %s:%d failed", self.sysid, msg.get_type(),
                              *addr)
        self._flush_events()

    def _dispatch(self, msg: mavlink.MAVLink_message, wall: float) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            if msg.type == mavlink.MAV_TYPE_GCS:
                self._last_gcs = wall
        elif kind == "COMMAND_LONG":
            p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                 msg.param7)
            self._command(msg, CommandArgs(p, msg.param5, msg.param6))
        elif kind == "COMMAND_INT":
            p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y),
                 msg.z)
            self._command(msg, CommandArgs(p, msg.x / 1e7, msg.y / 1e7, msg.frame))
        elif kind == "SET_MODE":
            mode = parse_mode(msg.custom_mode)
            if mode is not None:
                self.model.set_mode(mode)
        elif kind == "SET_POSITION_TARGET_GLOBAL_INT":
            self._setpoint(setpoints.from_global_int(msg, self.model.frame))
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            self._setpoint(setpoints.from_local_ned(msg, self.model.position))
        elif kind == "TIMESYNC":
            if msg.tc1 == 0:  # a request; a reply to someone else's request is not ours
                self.send(telemetry.timesync_reply(self.model, msg.ts1))
        elif kind == "SETUP_SIGNING":
            self._setup_signing(msg)
        elif kind == "MISSION_SET_CURRENT":
            self.model.set_current(msg.seq)
        elif kind == "PARAM_REQUEST_LIST":
            for name in self.model.params.names():
                self._send_param(name)
        elif kind == "PARAM_REQUEST_READ":
            names = self.model.params.names()
            if 0 <= msg.param_index < len(names):
                self._send_param(names[msg.param_index])
            elif msg.param_id in names:
                self._send_param(msg.param_id)
        elif kind == "PARAM_SET":
            if msg.param_id in self.model.params.names():
                if self.model.params.set(msg.param_id, msg.param_value) and self.param_file:
                    self.model.params.save(self.param_file)  # as ArduPilot: every set is kept
                self._send_param(msg.param_id)
        else:
            self.missions.handle(msg, wall)

    def _sign_with(self, key: bytes | None, stamp: int = 0) -> None:
        """Sign with `key` from now on (None: stop signing), keeping the drop count."""
        dropped = self.signing.reject_count if self.signing is not None else 0
        self.signing = None if key is None else SigningState(key)
        self._mav.signing.secret_key = key
        self._mav.signing.sign_outgoing = key is not None
        if self.signing is not None:
            self.signing.reject_count = dropped
            self.signing.timestamp = max(self.signing.timestamp, stamp)
            self._mav.signing.timestamp = self.signing.timestamp
        self._parsers.clear()  # every sender's next frame is checked under the new rule

    def _setup_signing(self, msg: mavlink.MAVLink_message) -> None:
        """SETUP_SIGNING from a signed link (a vehicle without a key takes none: any local
        process could set it); an all-zero key turns signing off, as on ArduPilot."""
        if self.signing is None:
            log.warning("vehicle %d: SETUP_SIGNING over an unsigned link ignored", self.sysid)
            return
        key = bytes(msg.secret_key)
        self._sign_with(key if any(key) else None, msg.initial_timestamp)

    def _setpoint(self, setpoint: setpoints.Setpoint | None) -> None:
        """No ack exists for setpoints; ArduCopter drops the ones it cannot use silently."""
        if setpoint is not None:
            self.model.guided_setpoint(setpoint.position, setpoint.velocity)

    def _command(self, msg: mavlink.MAVLink_message, args: CommandArgs) -> None:
        """Every COMMAND_* gets a COMMAND_ACK; an unknown one gets MAV_RESULT_UNSUPPORTED."""
        follow_up: mavlink.MAVLink_message | None = None
        try:
            result = flight_command(self.model, msg.command, args)
            if result is None:
                result, follow_up = self._message_command(msg.command, args)
        except Exception:
            log.exception("vehicle %d: command %d failed", self.sysid, msg.command)
            result, follow_up = mavlink.MAV_RESULT_FAILED, None
        self.send(mavlink.MAVLink_command_ack_message(
            msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))
        if follow_up is not None:
            self.send(follow_up)

    def _message_command(self, command: int, args: CommandArgs
                         ) -> tuple[int, mavlink.MAVLink_message | None]:
        p = args.params
        msg_id = as_index(p[0])
        about_a_message = (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                           mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, mavlink.MAV_CMD_REQUEST_MESSAGE)
        if command in about_a_message:
            if msg_id is None:
                return mavlink.MAV_RESULT_DENIED, None
            return self._about_message(command, msg_id, p[1])
        if command == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return mavlink.MAV_RESULT_ACCEPTED, self._build(
                mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        if command == mavlink.MAV_CMD_GET_HOME_POSITION:
            return mavlink.MAV_RESULT_ACCEPTED, telemetry.home_position(self.model)
        if command == mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION:
            return mavlink.MAV_RESULT_ACCEPTED, protocol_version()
        if command == mavlink.MAV_CMD_PREFLIGHT_STORAGE:
            return self._storage(p[0]), None
        return mavlink.MAV_RESULT_UNSUPPORTED, None

    def _about_message(self, command: int, msg_id: int, interval_us: float
                       ) -> tuple[int, mavlink.MAVLink_message | None]:
        """SET_MESSAGE_INTERVAL, GET_MESSAGE_INTERVAL and REQUEST_MESSAGE of `msg_id`."""
        if command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            ok = math.isfinite(interval_us) and self.streams.set_interval_us(msg_id, interval_us)
            return (mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_DENIED), None
        if command == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            reply = mavlink.MAVLink_message_interval_message(
                msg_id, self.streams.interval_us(msg_id))
            return mavlink.MAV_RESULT_ACCEPTED, reply
        reply = self._build(msg_id)  # MAV_CMD_REQUEST_MESSAGE
        result = mavlink.MAV_RESULT_ACCEPTED if reply else mavlink.MAV_RESULT_UNSUPPORTED
        return result, reply

    def _build(self, msg_id: int) -> mavlink.MAVLink_message | None:
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return telemetry.autopilot_version(self.model, self.sysid)
        builder = ON_DEMAND.get(msg_id)
        return builder(self.model) if builder else None

    def _storage(self, action: float) -> int:
        """MAV_CMD_PREFLIGHT_STORAGE param1: 0 reloads the stored parameters, 1 stores them,
        2 resets them to their defaults (stored too). Not while armed: a reload could change
        a failsafe in flight."""
        if action not in (0.0, 1.0, 2.0):
            return mavlink.MAV_RESULT_UNSUPPORTED
        if self.param_file is None or self.model.armed:
            return mavlink.MAV_RESULT_DENIED
        params = self.model.params
        if action == 0.0:
            if not self.param_file.exists():
                return mavlink.MAV_RESULT_FAILED
            params.load(self.param_file)
            return mavlink.MAV_RESULT_ACCEPTED
        if action == 2.0:
            params.reset()
        params.save(self.param_file)
        return mavlink.MAV_RESULT_ACCEPTED

    def _send_param(self, name: str) -> None:
        params = self.model.params
        self.send(mavlink.MAVLink_param_value_message(
            name.encode(), params[name], mavlink.MAV_PARAM_TYPE_REAL32, len(params),
            params.index(name)))

    def _advance(self, wall: float) -> None:
        dt = self.clock.sim_at(wall) - self.model.sim_time
        if dt > 0:
            self.model.advance(dt)
        self._flush_events()

    def _flush_events(self) -> None:
        events, self.model.events = self.model.events, []
        for event in events:
            self.send(self._event_message(event))

    def _event_message(self, event: Event) -> mavlink.MAVLink_message:
        if event.kind in ("reached", "current"):
            assert isinstance(event.value, int), event  # the vehicle queues an item's seq
            if event.kind == "reached":
                return mavlink.MAVLink_mission_item_reached_message(event.value)
            return telemetry.mission_current(self.model, event.value)
        if event.kind == "mode":
            return telemetry.heartbeat(self.model)
        if event.kind == "home":  # ArduPilot sends the new home at once
            return telemetry.home_position(self.model)
        text = str(event.value)
        severity = (mavlink.MAV_SEVERITY_CRITICAL if text.startswith(("PreArm", "Arm:"))
                    else mavlink.MAV_SEVERITY_WARNING if text.startswith("Failsafe")
                    else mavlink.MAV_SEVERITY_NOTICE if "fence" in text.lower()  # as AC_Fence
                    else mavlink.MAV_SEVERITY_INFO)
        return mavlink.MAVLink_statustext_message(severity, text.encode()[:50], 0, 0)

    def _check_gcs(self, wall: float) -> None:
        """Lost ground-station heartbeats (FS_GCS_ENABLE, FS_GCS_TIMEOUT wall seconds) -> RTL,
        once per loss."""
        params = self.model.params
        if (params["FS_GCS_ENABLE"] == 0 or self._last_gcs is None
                or wall - self._last_gcs <= params["FS_GCS_TIMEOUT"]):
            return
        self._last_gcs = None
        self.model.trigger_failsafe("gcs")
        self._flush_events()

    def _expire_peers(self, wall: float) -> None:
        stale = [addr for addr, seen in self.peers.items() if wall - seen > PEER_TTL_S]
        for addr in stale:
            del self.peers[addr]
            self._parsers.pop(addr, None)
