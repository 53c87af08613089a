"""The bench's load run on a tiny swarm: positions counted, uploads answered."""

from __future__ import annotations

from swarmctl.bench.sim_capacity import run_load


def test_load_run_counts_positions_and_answers_uploads():
    result = run_load(3, seconds=1.0, rate_hz=10.0, mission_items=20)
    assert result.uploads_ok == 3
    assert 9 <= result.worst_count <= 12
    assert result.real_time and result.cpu_s > 0
