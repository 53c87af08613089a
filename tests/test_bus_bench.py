"""`swarmctl bench bus`: the measurement runs between real processes and the CLI checks input."""

from __future__ import annotations

import pytest

from swarmctl.bench.bus_codec import LABELS, measure_codec
from swarmctl.cli import main


@pytest.mark.slow
def test_codec_rows_come_from_a_real_two_process_run() -> None:
    rows = measure_codec([64 << 10], rounds=1, round_bytes=1 << 20, pings=3)
    assert [r.transport for r in rows] == ["TCP socket", *LABELS.values()]
    for row in rows:
        assert row.payload_bytes == 64 << 10
        assert row.messages == 16
        assert row.throughput_mb_s > 0
        assert 0 < row.latency_p50_ms < 1000


def test_bench_bus_refuses_zero_rounds(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "bus", "--rounds", "0"]) == 2
    assert "--rounds must be at least 1" in capsys.readouterr().err
