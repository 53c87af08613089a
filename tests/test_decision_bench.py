"""`swarmctl bench decision` end to end on a few states, and the clock it reads the actor by."""

from __future__ import annotations

import json

import torch

from swarmctl.bench.decision import actor_clock
from swarmctl.cli import main


def test_the_actor_clock_times_every_forward_call_and_lets_go_after() -> None:
    actor = torch.nn.Linear(3, 2)
    with actor_clock(actor) as spent:
        for _ in range(3):
            actor(torch.zeros(1, 3))
    actor(torch.zeros(1, 3))
    assert len(spent) == 3 and all(s > 0 for s in spent)
    assert not actor._forward_hooks and not actor._forward_pre_hooks


def test_bench_decision_times_the_shipped_policies_side_by_side(capsys) -> None:
    assert main(["bench", "decision", "--states", "4", "--repeats", "1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    rows = {r["policy"]: r for r in result["rows"]}
    assert rows["default"]["actor"] == "diffusion T=5" and rows["maddpg"]["actor"] == "MLP"
    for r in rows.values():
        assert r["decoder"] == "pipeline"
        # One actor call per pipeline step: at least one, at most one per UAV and the end.
        assert 1 <= r["actor_calls"] <= result["n_uavs"] + 1
        assert 0 < r["median_ms"] <= r["p90_ms"] and r["actor_ms"] > 0 and r["rest_ms"] > 0


def test_bench_decision_names_a_policy_it_cannot_load(capsys, tmp_path) -> None:
    assert main(["bench", "decision", "--policy", str(tmp_path / "none"), "--states", "1"]) == 2
    assert "--policy" in capsys.readouterr().err


def test_bench_decision_times_the_any_swarm_policies_beyond_the_fixed_size(capsys) -> None:
    """At N = 16 no fixed-size policy loads; the any-swarm ones are timed instead, their
    scorer's share read by the clock that wraps its numpy forward pass."""
    assert main(["bench", "decision", "--uavs", "16", "--states", "3", "--repeats", "1",
                 "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    rows = {r["policy"]: r for r in result["rows"]}
    assert result["n_uavs"] == 16 and set(rows) == {"gdm-set", "gdm-set-rl", "mlp-set-rl"}
    assert rows["mlp-set-rl"]["actor"] == "set MLP"
    assert rows["gdm-set"]["actor"] == "set diffusion T=5"
    for r in rows.values():
        assert 1 <= r["actor_calls"] <= 17 and 0 < r["actor_ms"] < r["median_ms"]
    assert main(["bench", "decision", "--uavs", "16", "--policy", "default", "--states",
                 "1"]) == 2
    assert "at N = 16" in capsys.readouterr().err
