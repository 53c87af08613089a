"""The seam between the controller and the wire: the two things `Controller.run()` opens.

A `Transport` opens a `CommandLink`, which addresses discovery, uploads, starts, returns
to launch, parameter reads and stream rates to one sysid each, and a `GroundListener`,
which hands every MAVLink message heard on the ground port, with its wall receive time,
to the controller. The controller decides what to do from those alone, as httpx's client
sends through a `BaseTransport`: the default is the real wire (`link.UdpTransport`, MAVSDK
and a pymavlink port monitor), and the tests fly the controller's decisions on scripted
vehicles (`tests/scripted_link.py`), keeping real UDP flights for the end-to-end tests.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Iterable
from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from swarmctl.flight.tlog import TlogWriter
from swarmctl.mission.items import MissionItem

OnMessage = Callable[[mavlink.MAVLink_message, float], None]
"""Called with each message heard and its wall receive time (`time.monotonic()`)."""


class LinkError(Exception):
    """A vehicle that could not be reached or refused what it was asked; names the sysid."""

    def __init__(self, sysid: int, reason: str):
        super().__init__(f"vehicle {sysid}: {reason}")
        self.sysid = sysid
        self.reason = reason


class CommandLink(Protocol):
    """Commands, each to one sysid; a vehicle that refuses or cannot be reached raises
    `LinkError` with the reason the outcome reports."""

    async def discover(self, sysids: Iterable[int], timeout_s: float) -> Collection[int]:
        """The sysids found as ArduPilot or PX4 autopilots, waiting at most `timeout_s`."""
        ...

    async def upload(self, sysid: int, items: tuple[MissionItem, ...]) -> float:
        """Upload, read back and compare (a mission not exactly as planned is a
        `LinkError`); the seconds it took."""
        ...

    async def start(self, sysid: int) -> None:
        """Arm and start the uploaded mission."""
        ...

    async def return_to_launch(self, sysid: int) -> None:
        ...

    async def read_floats(self, sysid: int, names: tuple[str, ...]) -> dict[str, float] | None:
        """Float parameters by name, or None when one could not be read."""
        ...

    async def set_rates(self, sysid: int, rate_hz: float) -> None:
        """Position and landed state at `rate_hz` (wall clock): they date take-off and
        landing. Best effort: a rate not set is logged, not raised."""
        ...

    def dropped(self, port: int | None = None) -> int:
        """Frames heard on vehicle `port` (None: on all) that failed the signing check."""
        ...

    def close(self) -> None:
        ...


class GroundListener(Protocol):
    """The ground-port listener, already feeding its `OnMessage`."""

    @property
    def dropped(self) -> int:
        """Frames that failed the signing check."""
        ...

    def close(self) -> None:
        ...


class Transport(Protocol):
    """Opens the controller's link and listener; the arguments are `ControllerConfig`'s."""

    async def listen(self, port: int, on_message: OnMessage, tlog: TlogWriter | None,
                     host: str, signing_key: bytes | None) -> GroundListener:
        """Start hearing the ground port (every frame also to `tlog`); OSError if taken."""
        ...

    async def connect(self, ports: Iterable[int], host: str,
                      signing_key: bytes | None) -> CommandLink:
        """A link to the vehicles that send to `ports`; OSError if one cannot be bound."""
        ...
