"""The vehicle's side of the MAVLink mission protocol: upload, download, clear, with re-requests.

No socket here: messages come in as pymavlink objects with the wall time, replies go out
through `send`. Only the _INT variants are spoken (MISSION_REQUEST_INT, MISSION_ITEM_INT);
a legacy MISSION_REQUEST or MISSION_ITEM is answered with MISSION_ACK UNSUPPORTED, which is
what MAVSDK itself does, so a client learns at once rather than by timeout.

Three plans are kept apart, as ArduPilot keeps them: the mission, the fence and the rally
points (MAV_MISSION_TYPE_MISSION, _FENCE, _RALLY), each with its own item check and its own
transfer state, so uploading one never touches another. Only the mission has a home item 0.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicles_sim.fence import check_fence_item, fence_problem
from vehicles_sim.mission import DEFAULT_CAPACITY, MissionItem, check_item
from vehicles_sim.rally import check_rally_item

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
FENCE = mavlink.MAV_MISSION_TYPE_FENCE
RALLY = mavlink.MAV_MISSION_TYPE_RALLY

REQUEST_TIMEOUT_S = 1.5
MAX_RETRIES = 5
"""The mission protocol's defaults: re-request after 1.5 s of silence, give up after 5 tries."""
FENCE_CAPACITY = 100
RALLY_CAPACITY = 100
"""Fence and rally items a vehicle stores (ArduPilot's limits depend on the board's storage)."""

Send = Callable[[mavlink.MAVLink_message], None]
Items = Callable[[], list[MissionItem]]
Replace = Callable[[list[MissionItem]], None]


def _no_problem(items: Sequence[MissionItem]) -> str | None:
    return None


@dataclass(frozen=True)
class Plan:
    """One stored list: how to read and replace it, and what the vehicle accepts in it (each
    item, and a whole upload: a reason to refuse it is answered MAV_MISSION_ERROR)."""

    items: Items
    replace: Replace
    check: Callable[[MissionItem], int]
    capacity: int
    problem: Callable[[Sequence[MissionItem]], str | None] = _no_problem


@dataclass
class _Upload:
    partner: tuple[int, int]
    mission_type: int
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
    """Stores one vehicle's plans and runs transfers with any ground station. The fence and
    rally plans exist when their (read, replace) pair is given; without one, that type is
    answered MAV_MISSION_UNSUPPORTED."""

    def __init__(
        self,
        send: Send,
        items: Items,
        on_mission: Replace,
        capacity: int = DEFAULT_CAPACITY,
        timeout_s: float = REQUEST_TIMEOUT_S,
        max_retries: int = MAX_RETRIES,
        fence: tuple[Items, Replace] | None = None,
        rally: tuple[Items, Replace] | None = None,
    ):
        self._send = send
        self._plans = {MISSION: Plan(items, on_mission, check_item, capacity)}
        if fence is not None:
            self._plans[FENCE] = Plan(*fence, check_fence_item, FENCE_CAPACITY, fence_problem)
        if rally is not None:
            self._plans[RALLY] = Plan(*rally, check_rally_item, RALLY_CAPACITY)
        self.timeout_s = timeout_s
        self.max_retries = max_retries
        self._uploads: dict[int, _Upload] = {}
        self._finished: dict[int, tuple[tuple[int, int], int]] = {}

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
            up = self._uploads.get(msg.mission_type)
            if up is not None and up.partner == partner:
                del self._uploads[msg.mission_type]
        elif kind == "MISSION_REQUEST_LIST":
            plan = self._plans.get(msg.mission_type)
            if plan is None:
                self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, msg.mission_type)
            else:
                self._send(mavlink.MAVLink_mission_count_message(
                    partner[0], partner[1], len(plan.items()), msg.mission_type))
        elif kind == "MISSION_REQUEST_INT":
            self._on_request(msg, partner)
        elif kind == "MISSION_REQUEST":
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, msg.mission_type)
        elif kind == "MISSION_CLEAR_ALL":
            self._on_clear(msg.mission_type, partner)
        elif kind == "MISSION_ACK":
            pass
        else:
            return False
        return True

    def tick(self, now: float) -> None:
        """Re-request each awaited item after a timeout; cancel a transfer after
        `max_retries` silent tries."""
        for mission_type, up in list(self._uploads.items()):
            if now - up.last_request < self.timeout_s:
                continue
            if up.retries >= self.max_retries:
                self._ack(up.partner, mavlink.MAV_MISSION_OPERATION_CANCELLED, mission_type)
                del self._uploads[mission_type]
                continue
            up.retries += 1
            self._request(up, now)

    @property
    def uploading(self) -> bool:
        return bool(self._uploads)

    def _on_count(self, msg: mavlink.MAVLink_message, partner: tuple[int, int],
                  now: float) -> None:
        mission_type = msg.mission_type
        plan = self._plans.get(mission_type)
        if plan is None:
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)
            return
        up = self._uploads.get(mission_type)
        if up is not None and up.partner != partner:
            self._ack(partner, mavlink.MAV_MISSION_DENIED, mission_type)
            return
        if msg.count > plan.capacity:
            self._uploads.pop(mission_type, None)
            self._ack(partner, mavlink.MAV_MISSION_NO_SPACE, mission_type)
            return
        if msg.count == 0:
            self._uploads.pop(mission_type, None)
            plan.replace([])
            self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mission_type)
            return
        self._finished.pop(mission_type, None)
        self._uploads[mission_type] = _Upload(partner, mission_type, msg.count, [], now)
        self._request(self._uploads[mission_type], now)

    def _on_item(self, msg: mavlink.MAVLink_message, partner: tuple[int, int],
                 now: float) -> None:
        mission_type = msg.mission_type
        up = self._uploads.get(mission_type)
        if up is None or up.partner != partner:
            if self._finished.get(mission_type) == (partner, msg.seq + 1):
                self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mission_type)
            return
        if msg.seq != up.next_seq:
            up.retries = 0  # the partner is alive, only out of step: ask again
            self._request(up, now)
            return
        plan = self._plans[mission_type]
        item = item_from_message(msg)
        result = plan.check(item)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            del self._uploads[mission_type]
            self._ack(partner, result, mission_type)
            return
        up.items.append(item)
        up.retries = 0
        if up.next_seq < up.count:
            self._request(up, now)
            return
        del self._uploads[mission_type]
        problem = plan.problem(up.items)
        if problem is not None:  # ArduPilot's words, then its verdict, as it sends them
            self._text(problem)
            self._text("Fence validation failed")
            self._ack(partner, mavlink.MAV_MISSION_ERROR, mission_type)
            return
        self._finished[mission_type] = (partner, up.count)
        plan.replace(up.items)
        self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mission_type)

    def _on_request(self, msg: mavlink.MAVLink_message, partner: tuple[int, int]) -> None:
        plan = self._plans.get(msg.mission_type)
        if plan is None:
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, msg.mission_type)
            return
        items = plan.items()
        if msg.seq >= len(items):
            self._ack(partner, mavlink.MAV_MISSION_INVALID_SEQUENCE, msg.mission_type)
            return
        self._send(item_to_message(items[msg.seq], partner))

    def _on_clear(self, mission_type: int, partner: tuple[int, int]) -> None:
        """MISSION_CLEAR_ALL of one plan, or of all three with MAV_MISSION_TYPE_ALL."""
        if mission_type == mavlink.MAV_MISSION_TYPE_ALL:
            cleared = list(self._plans.values())
        elif mission_type in self._plans:
            cleared = [self._plans[mission_type]]
        else:
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)
            return
        for plan in cleared:
            plan.replace([])
        self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mission_type)

    def _request(self, up: _Upload, now: float) -> None:
        up.last_request = now
        self._send(mavlink.MAVLink_mission_request_int_message(
            up.partner[0], up.partner[1], up.next_seq, up.mission_type))

    def _ack(self, partner: tuple[int, int], result: int, mission_type: int) -> None:
        self._send(mavlink.MAVLink_mission_ack_message(
            partner[0], partner[1], result, mission_type))

    def _text(self, text: str) -> None:
        self._send(mavlink.MAVLink_statustext_message(
            mavlink.MAV_SEVERITY_WARNING, text.encode()[:50], 0, 0))
