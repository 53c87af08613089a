"""Pure RL for the any-swarm policy: each visited step's credit goes to the moves whose
completed pipelines reach the highest U, no oracle or search is consulted, and
`swarmctl train-set --algo ...-rl` ships a policy that `swarmctl eval` scores."""

from __future__ import annotations

import csv
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

import policies.set_rl as set_rl
from policies.env.decision import execute
from policies.pipeline import Step, lookahead, terminal_constants, walk
from policies.set_actor import SetConfig, SetPolicy, make_scorer, step_tokens
from policies.set_train import train_seed
from policies.train import EnvSpec
from swarmctl.cli import main


def scorer_of(actor: str = "mlp") -> SetPolicy:
    with torch.random.fork_rng():
        torch.manual_seed(5)
        return SetPolicy(make_scorer(SetConfig(actor=actor, hidden=16, diffusion_steps=2)))


def forced_utility(state, policy: SetPolicy, forced: dict[Step, tuple[int, int]]) -> float:
    """U of the arg-max pipeline with the (cut, next) moves in `forced` taken where it
    reaches their steps: built here from the public pieces, not from `set_rl`."""
    const = terminal_constants(state)
    ahead = lookahead(state, const)

    def choose(step, _ahead, _const):
        at = step_tokens(state, step, ahead, const)
        if len(at.cut) == 0:
            return None
        if step in forced:
            end, nxt = forced[step]
        else:
            k = int(np.argmax(policy.score(at.tokens)))
            end, nxt = int(at.cut[k]), int(at.nxt[k])
        return end, nxt, at.grid.both[:, end, nxt]

    return execute(state, walk(state, choose)).utility


@pytest.mark.parametrize(("n_uavs", "model", "size"), [(4, "yolov5s", 640), (7, "alexnet", 224)])
def test_credit_goes_to_the_moves_whose_completed_pipelines_reach_the_highest_u(
        n_uavs: int, model: str, size: int) -> None:
    policy = scorer_of()
    env = EnvSpec(n_uavs=n_uavs, model=model, input_size=size).make()
    checked = 0
    for k in range(4):
        env.reset(seed=train_seed(77, k))
        state = env.decision
        rng = np.random.default_rng(k)
        steps, greedy, _ = set_rl.credit(state, policy.score, 6, 0.5, rng)
        assert greedy == pytest.approx(forced_utility(state, policy, {}))
        const = terminal_constants(state)
        ahead = lookahead(state, const)
        for credited in steps:
            assert credited.target.sum() == pytest.approx(1.0)
            assert np.count_nonzero(credited.target) <= 6
        # The first step is the leader's, at cut 0: check its credit by brute force.
        first = step_tokens(state, Step.first(), ahead, const)
        np.testing.assert_array_equal(steps[0].tokens, first.tokens)
        order = np.argsort(-policy.score(first.tokens), kind="stable")[:6]
        utility = np.array([forced_utility(state, policy, {Step.first(): (
            int(first.cut[i]), int(first.nxt[i]))}) for i in order])
        best = set(order[utility >= utility.max() - 1e-12].tolist())
        assert set(np.flatnonzero(steps[0].target).tolist()) == best
        checked += 1
    assert checked == 4


def test_credit_runs_where_no_oracle_can() -> None:
    """At N = 40 the exact DP's value table alone would take terabytes: the credit is
    rollouts of the policy itself."""
    env = EnvSpec(n_uavs=40, model="yolov5s", input_size=320).make()
    env.reset(seed=train_seed(78, 0))
    steps, greedy, improved = set_rl.credit(env.decision, scorer_of().score, 4, 0.3,
                                            np.random.default_rng(0))
    assert steps and improved >= 0.0
    assert greedy == pytest.approx(forced_utility(env.decision, scorer_of(), {}))


@pytest.fixture(scope="module")
def tiny_rl_policy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("set-rl")
    assert main(["train-set", "--algo", "gdm-set-rl", "--rounds", "2", "--sizes", "3,5",
                 "--hidden", "16", "--steps", "2", "--out", str(out)]) == 0
    return out


def test_train_set_rl_writes_its_policy_and_round_log_with_no_teacher(
        tiny_rl_policy: Path) -> None:
    meta = json.loads((tiny_rl_policy / "policy.json").read_text())
    assert meta["algo"] == "gdm-set-rl" and meta["teacher"] is None
    assert meta["sizes"] == [3, 5] and meta["rl"]["rounds"] == 2
    rows = list(csv.DictReader((tiny_rl_policy / "rl.csv").open()))
    assert [int(r["round"]) for r in rows] == [0, 1]
    assert all(np.isfinite(float(r["validation_gain"])) for r in rows)  # first and last


def test_eval_scores_the_pure_rl_set_policy(
        tiny_rl_policy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with warnings.catch_warnings():  # 3 states: resamples in which the oracle gains nothing
        warnings.simplefilter("error", RuntimeWarning)
        rc = main(["eval", "--against", "gdm-set-rl,decoder-only", "--set-rl-policy",
                   str(tiny_rl_policy), "--uavs", "5", "--states", "3", "--json",
                   "--out", str(tmp_path)])
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    low, high = report["methods"]["gdm-set-rl"]["margin_ci95"]
    assert low <= report["methods"]["gdm-set-rl"]["margin_vs_decoder_only"] <= high
    assert list(report["methods"]) == ["gdm-set-rl", "decoder-only", "oracle"]
    assert report["methods"]["gdm-set-rl"]["expert"] == "none"
    assert (tmp_path / "fig6_set_rl.png").stat().st_size > 10_000  # its learning curve
