"""`swarmctl eval`: the JSON schema, the oracle as the yardstick, plots, and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from policies.evaluate import Scores, summarise, t_975
from swarmctl.cli import main


@pytest.fixture(scope="module")
def tiny_policy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("policy")
    assert main(["train", "--algo", "maddpg", "--episodes", "1", "--set", "learning_starts=64",
                 "--set", "batch_size=32", "--set", "update_every=20", "--out", str(out)]) == 0
    return out


def test_eval_json_has_every_method_with_the_issue_s_fields(
        tiny_policy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = str(tiny_policy)
    rc = main(["eval", "--policy", p, "--maddpg", p, "--maddpg-pp", p, "--against", "all",
               "--states", "6", "--json", "--out", str(tmp_path)])
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    methods = report["methods"]
    assert list(methods) == ["gdm-maddpg", "maddpg", "maddpg-pp", "greedy", "best-single",
                             "oracle"]
    for m in methods.values():
        assert {"utility", "utility_vs_oracle", "ci95", "aoi_s", "completion_rate"} <= set(m)
        assert len(m["ci95"]) == 2 and m["ci95"][0] <= m["ci95"][1]
        assert 0.0 <= m["completion_rate"] <= 1.0
        assert m["gap_closed"] <= 1.0 + 1e-9
    assert methods["oracle"]["utility_vs_oracle"] == 1.0
    assert methods["oracle"]["utility"] >= max(m["utility"] for m in methods.values())
    assert methods["gdm-maddpg"] == methods["maddpg"]  # the same policy, the same states
    assert methods["gdm-maddpg"]["expert"] == "oracle" and "expert" not in methods["greedy"]
    assert json.loads((tmp_path / "eval.json").read_text()) == report
    assert (tmp_path / "fig8_task_size.png").stat().st_size > 10_000
    assert (tmp_path / "fig6_training.png").stat().st_size > 10_000


def test_fraction_of_oracle_is_the_ratio_of_means_with_a_t_interval_over_seeds() -> None:
    def scores(u: list[float]) -> Scores:
        n = len(u)
        return Scores(np.array(u), np.ones(n), np.ones(n, bool), np.zeros(n), np.ones(n),
                      np.full(n, -1.0))

    results = {"oracle": [scores([1.0, 3.0])],
               "two-seeds": [scores([0.5, 1.5]), scores([1.0, 2.0])]}
    s = summarise(results)
    assert s["oracle"].utility_vs_oracle == 1.0
    assert s["two-seeds"].utility_vs_oracle == pytest.approx((0.5 + 0.75) / 2)
    half = t_975(1) * np.std([0.5, 0.75], ddof=1) / np.sqrt(2)
    assert s["two-seeds"].ci95 == pytest.approx((0.625 - half, 0.625 + half))
    # assigning nothing scores -1: the oracle's mean 2 is 3 above it, the seeds' 2 and 2.5
    assert s["two-seeds"].gap_closed == pytest.approx((2.0 / 3.0 + 2.5 / 3.0) / 2)
    assert s["oracle"].gap_closed == 1.0


def test_unknown_method_and_missing_policy_are_user_errors(tmp_path: Path) -> None:
    assert main(["eval", "--against", "nope", "--out", str(tmp_path)]) == 2
    assert main(["eval", "--policy", str(tmp_path / "none"), "--against", "gdm-maddpg",
                 "--out", str(tmp_path)]) == 2
