"""MAVLink telemetry logs (.tlog) as MAVProxy and QGroundControl write them.

Each record is the wall-clock receive time in microseconds since the Unix epoch, 8 bytes
big-endian, followed by one raw MAVLink packet exactly as it arrived; pymavlink's
`mavutil.mavlink_connection(path)` reads such a file back.
"""

from __future__ import annotations

import struct
import time
from pathlib import Path
from typing import BinaryIO

STAMP = struct.Struct(">Q")


def record(packet: bytes, unix_s: float) -> bytes:
    """One tlog record: the stamp and the packet."""
    return STAMP.pack(int(unix_s * 1e6)) + packet


class TlogWriter:
    """Appends packets to a .tlog file; flushes on close."""

    def __init__(self, path: Path):
        self.path = path
        self._file: BinaryIO = open(path, "wb")  # noqa: SIM115 (closed by close())
        self.packets = 0

    def write(self, packet: bytes, unix_s: float | None = None) -> None:
        self._file.write(record(packet, time.time() if unix_s is None else unix_s))
        self.packets += 1

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
