"""PROTOCOL_VERSION (message 300), which the pymavlink dialects here no longer define.

The MAVLink XML deprecated the message (2025-11) and pymavlink 2.4.50's copies of the XML
dropped it, but MAVSDK's and QGroundControl's definitions still have it. This class packs it
the way mavgen's generated classes do, from the message's definition: the five fields in
wire order (three uint16_t, then two uint8_t[8]: already sorted by size) and the CRC extra
that mavgen computes from those fields, 217. tests/test_vehicle_mission_items.py checks both
against a dialect that pymavlink's own generator builds from the definition.
"""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import ardupilotmega as mavlink

MSG_ID = 300
CRC_EXTRA = 217
MAVLINK_VERSION = 200
"""MAVLink 2 (version x 100), what the vehicle sends; it reads MAVLink 1 as well (100)."""
UNKNOWN_HASH = bytes(8)
"""The spec and library git hashes are unknown (pymavlink's XML carries none): zeros."""


class ProtocolVersionMessage(mavlink.MAVLink_message):
    """PROTOCOL_VERSION: the active, lowest and highest MAVLink versions (x 100) and the first
    8 bytes (not hex digits) of the spec's and the library's git hashes."""

    id = MSG_ID
    msgname = "PROTOCOL_VERSION"
    fieldnames = ["version", "min_version", "max_version", "spec_version_hash",
                  "library_version_hash"]
    ordered_fieldnames = fieldnames
    fieldtypes = ["uint16_t", "uint16_t", "uint16_t", "uint8_t", "uint8_t"]
    native_format = bytearray(b"<HHHBB")
    orders = [0, 1, 2, 3, 4]
    lengths = [1, 1, 1, 8, 8]
    array_lengths = [0, 0, 0, 8, 8]
    crc_extra = CRC_EXTRA
    unpacker = struct.Struct("<HHH8B8B")

    def __init__(self, version: int, min_version: int, max_version: int,
                 spec_version_hash: bytes, library_version_hash: bytes):
        super().__init__(MSG_ID, self.msgname)
        self._fieldnames = self.fieldnames
        self.version = version
        self.min_version = min_version
        self.max_version = max_version
        self.spec_version_hash = spec_version_hash
        self.library_version_hash = library_version_hash

    def pack(self, mav: mavlink.MAVLink, force_mavlink1: bool = False) -> bytes:
        payload = self.unpacker.pack(self.version, self.min_version, self.max_version,
                                     *self.spec_version_hash, *self.library_version_hash)
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


def protocol_version() -> ProtocolVersionMessage:
    """The vehicle's answer to MAV_CMD_REQUEST_PROTOCOL_VERSION / REQUEST_MESSAGE(300)."""
    return ProtocolVersionMessage(MAVLINK_VERSION, 100, MAVLINK_VERSION, UNKNOWN_HASH,
                                  UNKNOWN_HASH)
