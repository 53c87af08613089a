"""`swarmctl train-set` end to end on a tiny budget, and its policy in `swarmctl eval` and
`swarmctl run`'s policy choice at a swarm size no fixed-size policy serves."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from policies.env import EnvConfig, SwarmEnv
from policies.system_model import SystemConfig
from swarmctl.cli import main
from swarmctl.dnn.setup import make_policy


@pytest.fixture(scope="module")
def tiny_set_policy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("set-policy")
    assert main(["train-set", "--algo", "gdm-set", "--decisions", "24", "--epochs", "2",
                 "--sizes", "4,14", "--teacher-width", "4", "--hidden", "16", "--steps", "2",
                 "--out", str(out)]) == 0
    return out


def test_train_set_writes_the_policy_its_log_and_how_it_was_made(tiny_set_policy: Path) -> None:
    meta = json.loads((tiny_set_policy / "policy.json").read_text())
    assert meta["kind"] == "set-actor" and meta["algo"] == "gdm-set"
    assert meta["config"] == {"actor": "diffusion", "hidden": 16, "diffusion_steps": 2,
                              "prior_estimate": 0}
    assert meta["teacher"]["sizes"] == [4, 14] and meta["teacher"]["search_width"] == 4
    assert meta["decisions"] == 24
    rows = list(csv.DictReader((tiny_set_policy / "fit.csv").open()))
    assert [int(r["epoch"]) for r in rows] == [0, 1]
    assert (tiny_set_policy / "policy.safetensors").stat().st_size > 1000


def test_the_set_policy_is_evaluated_beyond_the_oracle(
        tiny_set_policy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["eval", "--against", "gdm-set,decoder-only", "--set-policy",
               str(tiny_set_policy), "--uavs", "16", "--states", "3", "--search-ms", "1",
               "--json", "--out", str(tmp_path)])
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    assert list(report["methods"]) == ["gdm-set", "decoder-only", "search-100x"]
    assert report["methods"]["gdm-set"]["expert"] == "teacher"
    assert "margin_vs_decoder_only" in report["methods"]["gdm-set"]


def test_a_run_takes_a_set_policy_by_name_at_any_swarm_size(tiny_set_policy: Path) -> None:
    env = SwarmEnv(EnvConfig(system=SystemConfig(n_uavs=13), models=(("alexnet", 224),)))
    observations, _ = env.reset(seed=0)
    choice = make_policy(str(tiny_set_policy), env)
    assert choice.not_learned is None
    actions = choice.policy.act(observations)
    assert set(actions) == set(env.agents)


def test_bad_sizes_are_user_errors(tmp_path: Path) -> None:
    assert main(["train-set", "--sizes", "1,4", "--out", str(tmp_path)]) == 2
    assert main(["train-set", "--sizes", "four", "--out", str(tmp_path)]) == 2
