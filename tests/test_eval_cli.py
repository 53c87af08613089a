"""`swarmctl eval`: the JSON schema, the oracle as the yardstick, plots, and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from policies.evaluate import METHODS, Scores, summarise, t_975
from swarmctl.cli import main
from swarmctl.cli.eval import METHOD_NAMES


@pytest.fixture(scope="module")
def tiny_policy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("policy")
    assert main(["train", "--algo", "maddpg", "--episodes", "1", "--set", "learning_starts=64",
                 "--set", "batch_size=32", "--set", "update_every=20", "--out", str(out)]) == 0
    return out


def test_eval_json_has_every_method_with_the_issue_s_fields(
        tiny_policy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = str(tiny_policy)
    rc = main(["eval", "--policy", p, "--rl-policy", p, "--maddpg", p, "--maddpg-pp", p,
               "--against", "all", "--states", "6", "--json", "--out", str(tmp_path)])
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    methods = report["methods"]
    assert list(methods) == list(METHOD_NAMES) == list(METHODS)
    assert report["reference"] == "oracle" and report["unavailable"] == {}
    for name, m in methods.items():
        assert {"utility", "utility_vs_oracle", "utility_vs_reference", "ci95", "aoi_s",
                "completion_rate", "decision_ms_median"} <= set(m)
        assert len(m["ci95"]) == 2 and m["ci95"][0] <= m["ci95"][1]
        assert 0.0 <= m["completion_rate"] <= 1.0
        assert m["gap_closed"] <= 1.0 + 1e-9
        assert m["decision_ms_median"] > 0.0
        assert ("margin_vs_decoder_only" in m) == (name != "decoder-only")
    assert methods["oracle"]["utility_vs_oracle"] == 1.0
    # the searches' budget is the learned policy's own decision time, and it is kept to
    assert report["search_budget_ms"] == pytest.approx(
        methods["gdm-maddpg"]["decision_ms_median"])
    assert methods["search"]["decision_ms_median"] < 10 * report["search_budget_ms"] + 20
    assert methods["oracle"]["utility"] >= max(m["utility"] for m in methods.values())
    def decisions(m: dict) -> dict:
        return {k: v for k, v in m.items() if k != "decision_ms_median"}  # wall clock

    assert decisions(methods["gdm-maddpg"]) == decisions(methods["maddpg"])  # same policy
    assert methods["gdm-maddpg"]["expert"] == "oracle" and "expert" not in methods["greedy"]
    assert json.loads((tmp_path / "eval.json").read_text()) == report
    assert (tmp_path / "fig8_task_size.png").stat().st_size > 10_000
    assert (tmp_path / "fig6_training.png").stat().st_size > 10_000


def test_fraction_of_oracle_is_the_ratio_of_means_with_a_t_interval_over_seeds() -> None:
    def scores(u: list[float]) -> Scores:
        n = len(u)
        return Scores(np.array(u), np.ones(n), np.ones(n, bool), np.zeros(n), np.ones(n),
                      np.full(n, -1.0), np.full(n, 1e-3))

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


@pytest.mark.parametrize("shift", [0.0, -10.0])
def test_the_margin_over_the_baseline_is_a_share_of_the_achievable_gain_whatever_the_sign(
        shift: float) -> None:
    """Reference 1 and 3, nothing -1: a gain of 3 is achievable. The baseline averages 1,
    the method 1.5: a margin of 1/6. Shifted by -10 every mean is negative, the method's
    ratio to the reference reads above 1, and its margin is still +1/6."""
    def scores(u: list[float]) -> Scores:
        n = len(u)
        return Scores(np.array(u) + shift, np.ones(n), np.ones(n, bool), np.zeros(n),
                      np.ones(n), np.full(n, -1.0 + shift), np.full(n, 1e-3))

    results = {"oracle": [scores([1.0, 3.0])], "decoder-only": [scores([0.5, 1.5])],
               "method": [scores([1.0, 2.0])]}
    s = summarise(results, baseline="decoder-only")
    assert s["method"].margin_vs_baseline == pytest.approx(1.0 / 6.0)
    assert s["method"].margin_ci95[0] <= 1.0 / 6.0 <= s["method"].margin_ci95[1]
    assert np.isnan(s["decoder-only"].margin_vs_baseline)
    assert s["method"].utility_vs_reference == pytest.approx((1.5 + shift) / (2.0 + shift))


def test_unknown_method_and_missing_policy_are_user_errors(tmp_path: Path) -> None:
    assert main(["eval", "--against", "nope", "--out", str(tmp_path)]) == 2
    assert main(["eval", "--policy", str(tmp_path / "none"), "--against", "gdm-maddpg",
                 "--out", str(tmp_path)]) == 2


def test_beyond_the_oracle_the_long_search_is_the_reference_and_the_rest_say_why_not(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["eval", "--against", "all", "--uavs", "16", "--model", "yolov5s-640",
               "--states", "3", "--search-ms", "1", "--json", "--out", str(tmp_path)])
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    assert report["reference"] == "search-100x" and report["search_budget_ms"] == 1.0
    assert list(report["methods"]) == ["gdm-set", "mlp-set", "gdm-set-rl", "mlp-set-rl",
                                       "greedy", "best-single", "decoder-only", "set-prior",
                                       "search", "search-100x"]
    assert report["methods"]["search-100x"]["utility_vs_reference"] == 1.0
    assert report["methods"]["search-100x"]["utility_vs_oracle"] is None
    unavailable = report["unavailable"]
    assert set(unavailable) == {"gdm-maddpg", "gdm-maddpg-rl", "maddpg", "maddpg-pp", "oracle"}
    assert "trained for N=9" in unavailable["gdm-maddpg"]
    assert "beyond the exact oracle" in unavailable["oracle"]


def test_an_unprofiled_model_is_a_user_error(tmp_path: Path) -> None:
    assert main(["eval", "--model", "resnet50", "--out", str(tmp_path)]) == 2
    assert main(["eval", "--model", "yolov5s-333", "--out", str(tmp_path)]) == 2


def test_beyond_the_fixed_size_policies_the_search_gets_the_auto_policys_time(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """At N = 16 `swarmctl run --policy auto` flies mlp-set-rl, so `search` gets its time."""
    rc = main(["eval", "--against", "gdm-set,mlp-set-rl,search", "--uavs", "16", "--model",
               "yolov5s-640", "--states", "3", "--json", "--out", str(tmp_path)])
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    assert report["search_budget_ms"] == pytest.approx(
        report["methods"]["mlp-set-rl"]["decision_ms_median"])
