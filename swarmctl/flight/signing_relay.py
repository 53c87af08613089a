"""MAVLink 2 signing for the controller's MAVSDK, which cannot sign: a relay per vehicle.

MAVSDK 4's Python package (its embedded C++ library included) has no signing call, and its
MAVLink parser takes signed frames without checking them. So a `SigningRelay` binds the
port MAVSDK would have bound (where the vehicle sends), passes MAVSDK only the frames that
pass the key's check (`vehicles_sim.signing`: signature first, then a fresh timestamp), and
signs what MAVSDK sends on its way to the vehicle. MAVSDK itself is given a pseudo-terminal
instead of a port (`SigningRelay` says why). `Verifier` and `Signer` are the pure part.
"""

from __future__ import annotations

import asyncio
import logging
import os
import pty
import tty
from collections import OrderedDict
from collections.abc import Callable
from typing import cast

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicles_sim.signing import SignedParser, SigningState, now_stamp

Address = tuple[str, int]

LINK_ID = 0
"""The one link id of every frame the controller signs (the vehicles key streams by link,
system and component, so this never collides with a vehicle's own stream)."""
MAX_SENDERS = 16
"""Sender addresses whose partial frames are kept; the least recently heard is dropped."""
TTY_BAUD = 921600
"""Only said in MAVSDK's URL: a pseudo-terminal has no line rate."""
MAX_BUFFERED = 1 << 20
"""Bytes waiting for MAVSDK to read beyond which the vehicle's frames are dropped, as a full
UDP socket would."""

log = logging.getLogger(__name__)


class Verifier:
    """The frames of a datagram that are correctly signed with the key, and fresh.

    Each sender has its own parser, so a stray byte from one socket cannot swallow another's
    frames; one `SigningState` serves them all, so a frame replayed from another socket is
    dropped too. Every other frame is counted, and logged at the 1st, 10th, 100th and every
    1000th, so a flood of forged frames cannot flood the log.
    """

    def __init__(self, key: bytes, where: str):
        self.state = SigningState(key)
        self._where = where
        self._parsers: OrderedDict[Address, SignedParser] = OrderedDict()

    @property
    def dropped(self) -> int:
        """Frames dropped: unsigned (MAVLink 1 included), signed with another key, replayed."""
        return self.state.dropped

    def messages(self, data: bytes, sender: Address) -> list[mavlink.MAVLink_message]:
        before = self.dropped
        try:
            parsed = self._parser(sender).parse_buffer(data) or []
        except mavlink.MAVError:
            del self._parsers[sender]  # only this sender's partial frame is lost
            parsed = []
        good = [m for m in parsed if m.get_type() != "BAD_DATA"]
        first = next((n for n in range(before + 1, self.dropped + 1)
                      if n in (1, 10, 100) or n % 1000 == 0), None)
        if first is not None:
            log.warning("%s: %d frames dropped so far (unsigned, signed with another key, or "
                        "replayed), the last from %s:%d", self._where, first, *sender)
        return good

    def _parser(self, sender: Address) -> SignedParser:
        parser = self._parsers.pop(sender, None)
        if parser is None:
            parser = SignedParser(self.state)
            if len(self._parsers) >= MAX_SENDERS:
                self._parsers.popitem(last=False)
        self._parsers[sender] = parser
        return parser


class Signer:
    """Re-packs the frames MAVSDK writes (MAVLink 1 or 2, unsigned; a byte stream, so a frame
    may span two reads) as signed MAVLink 2 frames with the same system, component and
    sequence number.

    The timestamp never goes back and grows by one per frame, as the spec asks; `floor` keeps
    it at or above the clock and what the vehicle has sent, so a vehicle whose clock runs
    ahead does not take our first frame for one replayed from the past.
    """

    def __init__(self, key: bytes, floor: Callable[[], int] = now_stamp):
        self._floor = floor
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._mav = mavlink.MAVLink(None)
        self._mav.signing.secret_key = key
        self._mav.signing.sign_outgoing = True
        self._mav.signing.link_id = LINK_ID
        self._mav.signing.timestamp = 0

    def sign(self, data: bytes) -> bytes:
        try:
            parsed = self._parser.parse_buffer(data) or []
        except mavlink.MAVError:
            self._parser = mavlink.MAVLink(None)
            self._parser.robust_parsing = True
            return b""
        out = bytearray()
        mav = self._mav
        for msg in parsed:
            if msg.get_type() == "BAD_DATA":
                continue
            mav.srcSystem, mav.srcComponent = msg.get_srcSystem(), msg.get_srcComponent()
            mav.seq = msg.get_seq()
            mav.signing.timestamp = max(mav.signing.timestamp, self._floor())
            out += msg.pack(mav)
        return bytes(out)


class _Socket(asyncio.DatagramProtocol):
    def __init__(self, on_datagram: Callable[[bytes, Address], None]):
        self.on_datagram = on_datagram
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: Address) -> None:
        self.on_datagram(data, addr)

    def error_received(self, exc: Exception) -> None:
        """ECONNREFUSED: the vehicle not listening (yet); UDP goes on."""


class _Stream(asyncio.Protocol):
    def __init__(self, on_data: Callable[[bytes], None]):
        self.on_data = on_data

    def data_received(self, data: bytes) -> None:
        self.on_data(data)


class SigningRelay:
    """Signs between MAVSDK (`mavsdk_url`) and the vehicle that sends to `host:port`.

    MAVSDK's end is a pseudo-terminal (mode 600), not a UDP port: MAVSDK binds UDP with
    SO_REUSEADDR, so any process on the machine could bind its port too, read what the
    relay passes it and have the relay sign its own frames. A terminal only this user (and
    root, who can read the key anyway) can open has no such door, and nothing but the relay
    reaches MAVSDK.
    """

    def __init__(self, key: bytes, host: str, port: int):
        self.verifier = Verifier(key, f"udp {host}:{port}")
        self.signer = Signer(key, lambda: max(now_stamp(), self.verifier.state.timestamp))
        self._vehicle_side = _Socket(self._from_vehicle)
        self._vehicle: Address | None = None
        """Where the vehicle is: the sender of the last frame that passed the check."""
        self._master, self._slave = pty.openpty()
        tty.setraw(self._slave)  # no echo, no line discipline: MAVLink is binary
        self.terminal = os.ttyname(self._slave)
        """MAVSDK's end: the pseudo-terminal's path."""
        os.chmod(self.terminal, 0o600)
        self._pipes: list[asyncio.BaseTransport] = []
        self._to_mavsdk: asyncio.WriteTransport | None = None

    @property
    def mavsdk_url(self) -> str:
        return f"serial://{self.terminal}:{TTY_BAUD}"

    @property
    def dropped(self) -> int:
        return self.verifier.dropped

    @classmethod
    async def open(cls, key: bytes, host: str, port: int) -> SigningRelay:
        """Bind `host:port` and open the terminal's master end; OSError if either fails."""
        relay = cls(key, host, port)
        loop = asyncio.get_running_loop()
        try:
            await loop.create_datagram_endpoint(lambda: relay._vehicle_side,
                                                local_addr=(host, port))
            reader, _ = await loop.connect_read_pipe(
                lambda: _Stream(relay._from_mavsdk), os.fdopen(relay._master, "rb", 0))
            relay._pipes.append(reader)
            writer, _ = await loop.connect_write_pipe(
                asyncio.Protocol, os.fdopen(os.dup(relay._master), "wb", 0))
            relay._pipes.append(writer)
            relay._to_mavsdk = writer
        except BaseException:
            relay.close()
            raise
        return relay

    def close(self) -> None:
        if self._vehicle_side.transport is not None:
            self._vehicle_side.transport.close()
        if not self._pipes:
            os.close(self._master)
        for pipe in self._pipes:  # each closes its own descriptor of the master end
            pipe.close()
        self._pipes = []
        self._to_mavsdk = None
        os.close(self._slave)

    def _from_vehicle(self, data: bytes, addr: Address) -> None:
        good = self.verifier.messages(data, addr)
        if not good or self._to_mavsdk is None:
            return
        self._vehicle = addr
        if self._to_mavsdk.get_write_buffer_size() < MAX_BUFFERED:
            self._to_mavsdk.write(b"".join(bytes(m.get_msgbuf()) for m in good))

    def _from_mavsdk(self, data: bytes) -> None:
        if self._vehicle is None or self._vehicle_side.transport is None:
            return
        signed = self.signer.sign(data)
        if signed:
            self._vehicle_side.transport.sendto(signed, self._vehicle)
