"""The tlog format: 8-byte big-endian microsecond stamps and raw packets pymavlink reads back."""

from __future__ import annotations

import struct

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from swarmctl.flight.tlog import TlogWriter, record


def _packet(seq: int, sysid: int) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    mav.seq = seq
    return mavlink.MAVLink_mission_item_reached_message(seq).pack(mav)


def test_record_is_stamp_then_packet() -> None:
    packet = _packet(3, 1)
    rec = record(packet, 1_700_000_000.123456)
    assert rec[:8] == struct.pack(">Q", 1_700_000_000_123_456)
    assert rec[8:] == packet


def test_pymavlink_reads_the_log_back_with_stamps(tmp_path) -> None:
    path = tmp_path / "flight.tlog"
    with TlogWriter(path) as tlog:
        for i in range(5):
            tlog.write(_packet(i, sysid=1 + i % 2), unix_s=1_700_000_000.0 + i * 0.25)
    assert tlog.packets == 5
    log = mavutil.mavlink_connection(str(path))
    got = []
    while (msg := log.recv_match()) is not None:
        got.append((msg.get_type(), msg.seq, msg.get_srcSystem(), msg._timestamp))
    assert got == [("MISSION_ITEM_REACHED", i, 1 + i % 2, 1_700_000_000.0 + i * 0.25)
                   for i in range(5)]
