"""`swarmctl bench oracle` end to end, on a tiny budget."""

from __future__ import annotations

import json

import pytest

from swarmctl.cli import main


def test_bench_oracle_json(capsys) -> None:
    assert (
        main(["bench", "oracle", "--states", "3", "--timing", "1", "--steps", "50",
              "--growth", "3,6", "--json"]) == 0
    )
    result = json.loads(capsys.readouterr().out)
    timing = result["oracle_timing"]
    assert {(r["model"], r["n_uavs"]) for r in timing} == {
        (m, n)
        for m in ("alexnet-224", "vgg16-224", "yolov5s-640", "yolov5s-320")
        for n in (5, 8, 10)
    }
    by_name = {r["policy"]: r for r in result["baselines"]}
    assert set(by_name) == {"oracle", "greedy", "best-single", "decoder-only", "set-prior",
                            "search", "leader-only", "random"}
    assert by_name["oracle"]["gap_to_oracle"] == 0.0
    assert all(r["gap_to_oracle"] >= 0.0 for r in by_name.values())
    assert result["env"]["steps"] == 50 and result["env"]["steps_per_s"] > 0
    growth = result["oracle_growth"]
    assert [r["n_uavs"] for r in growth] == [3, 6]
    # (2, L + 1, 2^(N-1) + 1, N) float64 at L = 25: 2 * 26 * 33 * 6 * 8 bytes at N = 6
    assert growth[1]["table_mb"] == pytest.approx(2 * 26 * 33 * 6 * 8 / 1e6)


def test_bench_oracle_rejects_bad_counts(capsys) -> None:
    assert main(["bench", "oracle", "--states", "0"]) == 2
    assert "--states must be at least 1" in capsys.readouterr().err
    assert main(["bench", "oracle", "--growth", "4,x"]) == 2
    assert main(["bench", "oracle", "--growth", "40"]) == 2
