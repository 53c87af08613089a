"""The vehicle's side of the MAVLink mission protocol: upload, download, clear, with re-requests.

No socket here: messages come in as pymavlink objects with the wall time, replies go out
through `send`. Only the _INT variants are spoken (MISSION_REQUEST_INT, MISSION_ITEM_INT);
a legacy MISSION_REQUEST or MISSION_ITEM is answered with MISSION_ACK UNSUPPORTED, which is
what MAVSDK itself does, so a client learns at once rather than by timeout.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicles_sim.mission import DEFAULT_CAPACITY, MissionItem, check_item

MISSION = mavlink.MAV_MISSION_TYPE_MISSION

REQUEST_TIMEOUT_S = 1.5
MAX_RETRIES = 5
"""The mission protocol's defaults: re-request after 1.5 s of silence, give up after 5 tries."""

Send = Callable[[mavlink.MAVLink_message], None]


@dataclass
class _Upload:
    partner: tuple[int, int]
    count: int
    items: list[MissionItem]
    last_request: float
    retries: int = 0

    @property
    def next_seq(self) -> int:
        return len(self.items)


def item_from_message(msg: mavlink.MAVLink_mission_item_int_message) -> MissionItem:
    return MissionItem(
        seq=msg.seq, frame=msg.frame, command=msg.command, current=msg.current,
        autocontinue=msg.autocontinue, param1=msg.param1, param2=msg.param2,
        param3=msg.param3, param4=msg.param4, x=msg.x, y=msg.y, z=msg.z,
        mission_type=msg.mission_type,
    )


def item_to_message(item: MissionItem, partner: tuple[int, int]
                    ) -> mavlink.MAVLink_mission_item_int_message:
    return mavlink.MAVLink_mission_item_int_message(
        partner[0], partner[1], item.seq, item.frame, item.command, item.current,
        item.autocontinue, item.param1, item.param2, item.param3, item.param4,
        item.x, item.y, item.z, item.mission_type,
    )


class MissionServer:
    """Stores the mission for one vehicle and runs transfers with any ground station."""

    def __init__(
        self,
        send: Send,
        items: Callable[[], list[MissionItem]],
        on_mission: Callable[[list[MissionItem]], None],
        capacity: int = DEFAULT_CAPACITY,
        timeout_s: float = REQUEST_TIMEOUT_S,
        max_retries: int = MAX_RETRIES,
    ):
        self._send = send
        self._items = items
        self._on_mission = on_mission
        self.capacity = capacity
        self.timeout_s = timeout_s
        self.max_retries = max_retries
        self._upload: _Upload | None = None
        self._finished: tuple[tuple[int, int], int] | None = None

    def handle(self, msg: mavlink.MAVLink_message, now: float) -> bool:
        """Act on a mission-protocol message; return False when `msg` is not one."""
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            self._on_count(msg, partner, now)
        elif kind == "MISSION_ITEM_INT":
            self._on_item(msg, partner, now)
        elif kind == "MISSION_ITEM":
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, msg.mission_type)
            self._upload = None
        elif kind == "MISSION_REQUEST_LIST":
            count = len(self._items()) if msg.mission_type == MISSION else 0
            self._send(mavlink.MAVLink_mission_count_message(
                partner[0], partner[1], count, msg.mission_type))
        elif kind == "MISSION_REQUEST_INT":
            self._on_request(msg, partner)
        elif kind == "MISSION_REQUEST":
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, msg.mission_type)
        elif kind == "MISSION_CLEAR_ALL":
            if msg.mission_type in (MISSION, mavlink.MAV_MISSION_TYPE_ALL):
                self._on_mission([])
            self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, msg.mission_type)
        elif kind == "MISSION_ACK":
            pass
        else:
            return False
        return True

    def tick(self, now: float) -> None:
        """Re-request the awaited item after a timeout; cancel after `max_retries` silent tries."""
        up = self._upload
        if up is None or now - up.last_request < self.timeout_s:
            return
        if up.retries >= self.max_retries:
            self._ack(up.partner, mavlink.MAV_MISSION_OPERATION_CANCELLED, MISSION)
            self._upload = None
            return
        up.retries += 1
        self._request(up, now)

    @property
    def uploading(self) -> bool:
        return self._upload is not None

    def _on_count(self, msg: mavlink.MAVLink_message, partner: tuple[int, int],
                  now: float) -> None:
        if msg.mission_type != MISSION:
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, msg.mission_type)
            return
        if self._upload is not None and self._upload.partner != partner:
            self._ack(partner, mavlink.MAV_MISSION_DENIED, MISSION)
            return
        if msg.count > self.capacity:
            self._upload = None
            self._ack(partner, mavlink.MAV_MISSION_NO_SPACE, MISSION)
            return
        if msg.count == 0:
            self._upload = None
            self._on_mission([])
            self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, MISSION)
            return
        self._finished = None
        self._upload = _Upload(partner, msg.count, [], now)
        self._request(self._upload, now)

    def _on_item(self, msg: mavlink.MAVLink_message, partner: tuple[int, int],
                 now: float) -> None:
        up = self._upload
        if up is None or up.partner != partner:
            if self._finished == (partner, msg.seq + 1):
                self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, MISSION)
            return
        if msg.seq != up.next_seq:
            up.retries = 0  # the partner is alive, only out of step: ask again
            self._request(up, now)
            return
        item = item_from_message(msg)
        result = (mavlink.MAV_MISSION_UNSUPPORTED if item.mission_type != MISSION
                  else check_item(item))
        if result != mavlink.MAV_MISSION_ACCEPTED:
            self._upload = None
            self._ack(partner, result, MISSION)
            return
        up.items.append(item)
        up.retries = 0
        if up.next_seq < up.count:
            self._request(up, now)
            return
        self._upload = None
        self._finished = (partner, up.count)
        self._on_mission(up.items)
        self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, MISSION)

    def _on_request(self, msg: mavlink.MAVLink_message, partner: tuple[int, int]) -> None:
        items = self._items() if msg.mission_type == MISSION else []
        if msg.seq >= len(items):
            self._ack(partner, mavlink.MAV_MISSION_INVALID_SEQUENCE, msg.mission_type)
            return
        self._send(item_to_message(items[msg.seq], partner))

    def _request(self, up: _Upload, now: float) -> None:
        up.last_request = now
        self._send(mavlink.MAVLink_mission_request_int_message(
            up.partner[0], up.partner[1], up.next_seq, MISSION))

    def _ack(self, partner: tuple[int, int], result: int, mission_type: int) -> None:
        self._send(mavlink.MAVLink_mission_ack_message(
            partner[0], partner[1], result, mission_type))
