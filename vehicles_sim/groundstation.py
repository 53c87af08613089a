"""A minimal blocking pymavlink ground station for one vehicle: tests and benches use it.

It binds its own UDP port and talks to the vehicle's listening address; the vehicle answers
to whoever talks to it. Uploads retry as a ground station should on a lossy link: MISSION_COUNT
again if no request comes, the last item again when nothing answers it.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable, Iterable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicles_sim.mission import MissionItem
from vehicles_sim.mission_transfer import item_from_message, item_to_message

Address = tuple[str, int]
MISSION = mavlink.MAV_MISSION_TYPE_MISSION


class GroundStation:
    """Send and receive MAVLink 2 as system `sysid`, component MAV_COMP_ID_MISSIONPLANNER."""

    def __init__(self, vehicle: Address, target_system: int = 1, sysid: int = 255,
                 bind: Address = ("127.0.0.1", 0)):
        self.vehicle = vehicle
        self.target = (target_system, mavlink.MAV_COMP_ID_AUTOPILOT1)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(bind)
        self.sysid = sysid
        self._mav = mavlink.MAVLink(None, srcSystem=sysid,
                                    srcComponent=mavlink.MAV_COMP_ID_MISSIONPLANNER)
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> GroundStation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def send(self, msg: mavlink.MAVLink_message) -> None:
        self.sock.sendto(msg.pack(self._mav), self.vehicle)

    def heartbeat(self) -> None:
        self.send(mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))

    def recv(self, types: Iterable[str], timeout_s: float = 2.0,
             where: Callable[[mavlink.MAVLink_message], bool] | None = None
             ) -> mavlink.MAVLink_message | None:
        """The next message of one of `types` from the target system, or None on timeout."""
        wanted = set(types)
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            self.sock.settimeout(left)
            try:
                data, _ = self.sock.recvfrom(4096)
            except TimeoutError:
                return None
            for msg in self._parser.parse_buffer(data) or []:
                if (msg.get_type() in wanted and msg.get_srcSystem() == self.target[0]
                        and (where is None or where(msg))):
                    return msg
        return None

    def command(self, command: int, *params: float, timeout_s: float = 2.0) -> int | None:
        """COMMAND_LONG; the COMMAND_ACK result, or None if none came."""
        p = [*params, *([0.0] * (7 - len(params)))]
        self.send(mavlink.MAVLink_command_long_message(*self.target, command, 0, *p))
        ack = self.recv(["COMMAND_ACK"], timeout_s,
                        lambda m: m.command == command and self._for_us(m))
        return None if ack is None else ack.result

    def _for_us(self, msg: mavlink.MAVLink_message) -> bool:
        """An answer addressed to this station (or to all): a vehicle's answers to other
        senders reach every station it knows, as the fuzz test's DENIED ack to another
        sender's REQUEST_MESSAGE once reached this one first."""
        return msg.target_system in (0, self.sysid)

    def upload(self, items: list[MissionItem], timeout_s: float = 30.0,
               retry_s: float = 0.5, mission_type: int = MISSION) -> int | None:
        """Upload `items` as a `mission_type` plan; the MISSION_ACK result, or None if the
        transfer never finished."""
        count = mavlink.MAVLink_mission_count_message(
            *self.target, len(items), mission_type)
        last: mavlink.MAVLink_message = count
        self.send(last)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = self.recv(["MISSION_REQUEST_INT", "MISSION_ACK"], retry_s,
                            lambda m: self._for_us(m) and m.mission_type == mission_type)
            if msg is None:
                self.send(last)
                continue
            if msg.get_type() == "MISSION_ACK":
                return msg.type
            last = item_to_message(items[msg.seq], self.target)
            self.send(last)
        return None

    def download(self, timeout_s: float = 10.0, retry_s: float = 0.5,
                 mission_type: int = MISSION) -> list[MissionItem] | None:
        """Download a `mission_type` plan with MISSION_REQUEST_INT, re-requesting what gets
        lost."""
        request_list = mavlink.MAVLink_mission_request_list_message(
            *self.target, mission_type)
        deadline = time.monotonic() + timeout_s
        count = None
        while count is None and time.monotonic() < deadline:
            self.send(request_list)
            msg = self.recv(["MISSION_COUNT"], retry_s, lambda m: m.mission_type == mission_type)
            count = None if msg is None else msg.count
        if count is None:
            return None
        items: list[MissionItem] = []
        while len(items) < count and time.monotonic() < deadline:
            self.send(mavlink.MAVLink_mission_request_int_message(
                *self.target, len(items), mission_type))
            msg = self.recv(["MISSION_ITEM_INT"], retry_s,
                            lambda m: m.seq == len(items) and m.mission_type == mission_type)
            if msg is not None:
                items.append(item_from_message(msg))
        self.send(mavlink.MAVLink_mission_ack_message(
            *self.target, mavlink.MAV_MISSION_ACCEPTED, mission_type))
        return items if len(items) == count else None
