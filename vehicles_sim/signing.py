"""MAVLink 2 message signing on the vehicle side: the key file, the clock, and a verifier that
keeps the spec's rules across every sender of one vehicle.

A signed link carries, after each frame, a link id, a 48-bit timestamp (10 us units since
2015-01-01 UTC) and the first 6 bytes of SHA-256(key + frame). A vehicle with a key signs
everything it sends and drops every frame that is unsigned (MAVLink 1 included), signed
with another key, or replayed: per (link id, system, component) the timestamp must grow,
and a stream heard for the first time may lag the newest timestamp seen by at most a minute.

pymavlink implements the check, but it records a stream's timestamp before it compares the
signature, so one forged frame with a far-future timestamp would lock that stream out; and
each pymavlink parser keeps its own timestamps, while the vehicle has one parser per sender
address (so one socket's bytes cannot eat another's), which would let a frame replayed
from a new socket pass. `SignedParser` checks the signature first and shares one state
across the vehicle's parsers.
"""

from __future__ import annotations

import hashlib
import hmac
import time
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicles_sim.bus.private_file import read_private_file

EPOCH_2015 = 1_420_070_400
"""1 January 2015 00:00 UTC in Unix seconds: where MAVLink signing timestamps start."""
NEW_STREAM_LAG = 60 * 100_000
"""How far (10 us units: one minute) a new stream's first timestamp may trail the newest."""
KEY_BYTES = 32


def now_stamp(unix_s: float | None = None) -> int:
    """The signing timestamp of `unix_s` (default: now)."""
    return int(((time.time() if unix_s is None else unix_s) - EPOCH_2015) * 100_000)


def load_signing_key(path: Path) -> bytes:
    """The 32-byte secret from a file of 64 hex digits on one line (readable by its owner
    only, as an ssh key); ValueError saying what is wrong."""
    text = read_private_file(path, "MAVLink signing key", 256).decode(errors="replace").strip()
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != KEY_BYTES or len(text) != 2 * KEY_BYTES:
        raise ValueError(f"MAVLink signing key {path}: expected {2 * KEY_BYTES} hex digits "
                         f"on one line (a {KEY_BYTES}-byte secret), e.g. from "
                         "`openssl rand -hex 32`")
    return key


class SigningState(mavlink.MAVLinkSigning):
    """One vehicle's receive-side signing state, shared by all its parsers."""

    def __init__(self, key: bytes) -> None:
        super().__init__()
        self.secret_key = key
        self.timestamp = now_stamp()
        # No unsigned message is taken (MAVLink 1 frames included); the callback is there
        # so pymavlink counts each frame it drops, unsigned or failing the check.
        self.allow_unsigned_callback = lambda mav, msg_id: False

    @property
    def dropped(self) -> int:
        """Frames dropped: unsigned, wrongly signed or replayed."""
        return self.reject_count


class SignedParser(mavlink.MAVLink):
    """A parser whose signature check follows the spec: verify, then judge the timestamp,
    and only an authentic frame moves a stream's timestamp forward."""

    def __init__(self, state: SigningState) -> None:
        super().__init__(None)
        self.signing = state
        self.robust_parsing = True

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        state = self.signing
        assert state.secret_key is not None
        want = hashlib.sha256(bytes(state.secret_key) + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(want, bytes(msgbuf[-6:])):
            return False
        link_id = msgbuf[-13]
        stamp = int.from_bytes(msgbuf[-12:-6], "little")
        stream = (link_id, srcSystem, srcComponent)
        last = state.stream_timestamps.get(stream)
        if last is not None and stamp <= last:
            return False  # a replay, or a frame older than one already taken
        if last is None and stamp + NEW_STREAM_LAG < state.timestamp:
            return False  # a "new" stream from far in the past: a replay from a new link
        state.stream_timestamps[stream] = stamp
        state.timestamp = max(state.timestamp, stamp)
        return True
