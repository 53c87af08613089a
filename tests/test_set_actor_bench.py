"""`swarmctl bench set-actors`: configurations found by their policy.json, seeds paired with the
MLP scorer's, the oracle as the reference where it runs and `decoder-only` beyond."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from policies.set_actor import SetConfig, make_scorer, save_set_policy
from swarmctl.cli import main


def write_runs(root: Path, correction: dict[str, float]) -> None:
    """Two seeds of an MLP and a T = 2 diffusion scorer. Each scorer is its prior plus a
    constant: the MLP's last bias, or the diffusion chain's (a constant eps gives a constant
    x_0), so every decision is the prior's and only the scores' offsets differ."""
    for label, config in (("mlp", SetConfig(actor="mlp", hidden=8)),
                          ("t2", SetConfig(actor="diffusion", hidden=8, diffusion_steps=2))):
        for seed in (0, 1):
            torch.manual_seed(seed)
            scorer = make_scorer(config)
            last = scorer.net[-1] if config.actor == "mlp" else scorer.body[-1]
            with torch.no_grad():
                last.bias.fill_(correction[label])
            save_set_policy(root / label / f"seed-{seed}", scorer, config, "test", "test")


def bench_json(runs: Path, uavs: str) -> list[dict]:
    from click.testing import CliRunner

    from swarmctl.cli import app

    result = CliRunner().invoke(app, ["bench", "set-actors", "--runs", str(runs), "--uavs", uavs,
                                      "--states", "4", "--seed", "5", "--json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.output)["rows"]


def test_scorers_that_decide_alike_tie_with_the_mlp_and_pair_seed_by_seed(
        tmp_path: Path) -> None:
    write_runs(tmp_path, {"mlp": 0.3, "t2": -2.0})
    rows = bench_json(tmp_path, "3,13")
    assert [(r["n_uavs"], r["config"], r["seeds"], r["reference"]) for r in rows] == [
        (3, "mlp", 2, "oracle"), (3, "T=2", 2, "oracle"),
        (13, "mlp", 2, "decoder-only"), (13, "T=2", 2, "decoder-only")]
    for mlp, t2 in (rows[:2], rows[2:]):
        assert mlp["vs_mlp"] is None
        assert t2["vs_mlp"] == 0.0 and t2["vs_mlp_ci95"] == [0.0, 0.0]
        assert t2["margin_vs_decoder_only"] == mlp["margin_vs_decoder_only"]
        assert t2["gain"] == mlp["gain"]
    assert rows[0]["gain"] <= 1.0 + 1e-12, "the oracle bounds every gain"
    # Beyond the oracle the gain is in decoder-only's own units: its gain minus one is the
    # margin over it.
    assert rows[2]["gain"] - 1.0 == pytest.approx(rows[2]["margin_vs_decoder_only"])


def test_runs_without_an_mlp_scorer_are_refused(tmp_path: Path) -> None:
    write_runs(tmp_path, {"mlp": 0.0, "t2": 0.0})
    for seed_dir in (tmp_path / "mlp").iterdir():
        for f in seed_dir.iterdir():
            f.unlink()
        seed_dir.rmdir()
    assert main(["bench", "set-actors", "--runs", str(tmp_path), "--uavs", "3"]) == 2
