"""`swarmctl train` end to end on the real environment, tiny budgets: the loop runs, a seeded run
is reproducible to the last digit, a resumed run equals an uninterrupted one, files are safe."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from policies.checkpoint import load_policy, read_policy_meta
from policies.train import EnvSpec, read_log
from swarmctl.cli import main

TINY = ["--set", "learning_starts=64", "--set", "batch_size=32", "--set", "update_every=8"]


def _train(out: Path, *args: str) -> int:
    return main(["train", "--seed", "3", *TINY, *args, "--out", str(out)])


@pytest.mark.slow
def test_gdm_maddpg_seeded_run_resumes_to_the_same_last_digit(tmp_path: Path) -> None:
    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    assert _train(straight, "--algo", "gdm-maddpg", "--episodes", "2") == 0
    assert _train(resumed, "--algo", "gdm-maddpg", "--episodes", "1") == 0
    assert _train(resumed, "--algo", "gdm-maddpg", "--episodes", "2", "--resume") == 0
    a, b = read_log(straight / "episodes.csv"), read_log(resumed / "episodes.csv")
    assert [r["episode"] for r in a] == [0.0, 1.0]
    for key in ("steps", "reward", "utility", "epsilon", "critic_loss", "actor_loss"):
        assert [r[key] for r in a] == [r[key] for r in b], key
    assert (straight / "policy.safetensors").read_bytes() == (
        resumed / "policy.safetensors").read_bytes()
    meta = json.loads((straight / "policy.json").read_text())
    assert meta["algo"] == "gdm-maddpg" and meta["config"]["actor"] == "diffusion"
    assert meta["env"]["route"] is None and len(meta["agents"]) == 9


def test_checkpoint_files_are_safetensors_not_pickles(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert _train(out, "--algo", "maddpg", "--episodes", "1") == 0
    for name in ("policy.safetensors", "training.safetensors", "replay.safetensors"):
        raw = (out / name).read_bytes()
        header_len = int.from_bytes(raw[:8], "little")
        header = json.loads(raw[8 : 8 + header_len])
        tensors = {k: v for k, v in header.items() if k != "__metadata__"}
        assert tensors and all({"dtype", "shape", "data_offsets"} <= set(v)
                               for v in tensors.values())
    config = read_policy_meta(out).config
    assert (config.expert, config.decoder) == ("oracle", "pipeline")  # the CLI's defaults
    env = EnvSpec().make()
    observations, _ = env.reset(seed=0)
    policy = load_policy(out, env)
    actions = policy.act(observations)
    assert set(actions) == set(policy.agents)
    assert all(0 <= c < 26 for c in actions.values())
    executed = env.evaluate(env.decode(actions)).executed
    assert executed == env.decode(actions)  # masked moves: no stage breaks a constraint


def test_maddpg_pp_trains_on_the_missions_planned_route(tmp_path: Path) -> None:
    out = tmp_path / "pp"
    mission = ["--mission", "missions/demo.yaml"]
    assert _train(out, "--algo", "maddpg", "--episodes", "1", *mission) == 0
    meta = json.loads((out / "policy.json").read_text())
    assert meta["algo"] == "maddpg-pp"
    assert len(meta["agents"]) == 4 and len(meta["env"]["route"]) == 6


def test_bad_override_is_a_user_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _train(tmp_path, "--set", "nonsense=1") == 2
    assert "FIELD=VALUE" in capsys.readouterr().err
    assert _train(tmp_path, "--set", "batch_size=lots") == 2
    assert _train(tmp_path, "--expert", "none", "--decoder", "pipeline") == 2
    assert "--decoder independent" in capsys.readouterr().err


@pytest.mark.slow
def test_sweep_trains_one_run_per_learning_rate_and_plots_fig7(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    assert _train(out, "--algo", "maddpg", "--expert", "none", "--episodes", "1",
                  "--sweep", "lr") == 0
    for label, lr in (("1e-2", 1e-2), ("1e-3", 1e-3), ("1e-4", 1e-4)):
        config = json.loads((out / label / "policy.json").read_text())["config"]
        assert config["lr_actor"] == lr and config["lr_critic"] == lr
        assert config["expert"] == "none"
    assert (out / "fig7_lr.png").stat().st_size > 10_000

