"""Judge policies against the oracle on held-out seeded decision states (Section 7.3).

Every method decides in the *same* states: state k is `env.reset(seed=state_seed(seed, k))`
(seeds far from the training episodes' `seed * 100003 + e`), and each method's joint action is
scored by `env.evaluate`, which leaves the state unchanged. Utility is U (Eq. 19); its fraction
of the oracle's is the ratio of the means over the states (U can be negative, so per-state
ratios are meaningless). The 95 % interval of that fraction is over training seeds (Student t)
where a learned method has several, else a seeded bootstrap over the states.

That fraction is very sensitive: U carries a large negative term that no decision changes
(theta u3 before the decision), so assigning nothing averages about -0.59 against the
oracle's +0.13 at N = 9, and a policy halfway between the two scores -170 % of the oracle.
`gap_closed`, (U - U_none) / (U_oracle - U_none) with U_none the empty assignment's utility in
the same states, reads as the share of the achievable improvement a method gets.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from policies.train import EnvSpec

if TYPE_CHECKING:
    from policies.env.swarm_env import SwarmEnv
    from policies.policy import Policy

METHODS = ("gdm-maddpg", "gdm-maddpg-rl", "maddpg", "maddpg-pp", "gdm-set", "mlp-set",
           "gdm-set-rl", "mlp-set-rl", "greedy", "best-single", "decoder-only", "set-prior",
           "search", "search-100x", "oracle")
"""The methods of `swarmctl eval --against all`, in table order."""

PolicyFactory = Callable[["SwarmEnv"], "Policy"]
"""env -> Policy (baselines read the env's exact state; learned policies ignore it)."""


def state_seed(seed: int, k: int) -> int:
    return 10**9 + seed * 10**6 + k


@dataclass(frozen=True)
class Scores:
    """Per-state results of one policy: arrays of length `states`."""

    utility: np.ndarray
    aoi_s: np.ndarray
    completed: np.ndarray
    energy_variance: np.ndarray
    """u3 (Eq. 22) after the decision: the spread of the UAVs' remaining energy."""
    task_gb: np.ndarray
    """l_q of the target whose data the task comes from (Fig. 8's x-axis)."""
    utility_none: np.ndarray
    """U of assigning nothing in the same state (the reference of `gap_closed`)."""
    decision_s: np.ndarray
    """Wall time of the policy's `act` in that state (one decision of all agents)."""


def score_states(factories: Mapping[str, list[PolicyFactory]], spec: EnvSpec, states: int,
                 seed: int) -> dict[str, list[Scores]]:
    """Every policy (one per training seed, for learned methods) on the same held-out states."""
    env = spec.make()
    rows: dict[str, list[list[tuple[float, float, bool, float, float, float, float]]]] = {
        name: [[] for _ in makers] for name, makers in factories.items()}
    for k in range(states):
        observations, _ = env.reset(seed=state_seed(seed, k))
        policies = {name: [make(env) for make in makers] for name, makers in factories.items()}
        swarm = env.swarm
        assert swarm is not None, "reset() draws the swarm"
        task_gb = float(swarm.route[min(swarm.leg, len(swarm.route) - 1), 2])
        nothing = env.evaluate(env.decode({})).utility
        for name, members in policies.items():
            for i, policy in enumerate(members):
                start = time.perf_counter()
                actions = policy.act(observations)
                took = time.perf_counter() - start
                out = env.evaluate(env.decode(actions))
                rows[name][i].append(
                    (out.utility, out.aoi_s, out.completed, out.u3, task_gb, nothing, took))
    return {name: [Scores(*(np.array(col) for col in zip(*r, strict=True))) for r in runs]
            for name, runs in rows.items()}


T_975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228)
"""Student t quantile 0.975 for 1..10 degrees of freedom."""


def t_975(df: int) -> float:
    """Student t 0.975 quantile: the table, then 1.96 + 2.4/df (within 0.01 beyond df 10)."""
    return T_975[df - 1] if df <= len(T_975) else 1.96 + 2.4 / df


def t_interval(values: np.ndarray) -> tuple[float, float]:
    """Student t 95 % interval of the mean of `values` (one per training seed, at least 2)."""
    half = t_975(len(values) - 1) * values.std(ddof=1) / np.sqrt(len(values))
    return float(values.mean() - half), float(values.mean() + half)


@dataclass(frozen=True)
class Summary:
    utility: float
    utility_vs_oracle: float
    """mean(U) / mean(U_oracle); nan where the oracle did not run."""
    ci95: tuple[float, float]
    """95 % interval of `utility_vs_reference`."""
    aoi_s: float
    completion_rate: float
    energy_variance: float
    seeds: int
    gap_closed: float = float("nan")
    """(U - U_none) / (U_ref - U_none), means over the states (see the module docstring)."""
    utility_vs_reference: float = float("nan")
    """mean(U) / mean(U_ref), U_ref the reference method's (`summarise`)."""
    decision_ms_median: float = float("nan")
    margin_vs_baseline: float = float("nan")
    """(U - U_base) / (U_ref - U_none), means over the same states: the share of the
    achievable gain by which this method beats the no-learning baseline."""
    margin_ci95: tuple[float, float] = (float("nan"), float("nan"))
    """Its paired 95 % interval (the same bootstrap draws, or Student t over seeds)."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready; a value that does not exist (AoI with no task completed, the ratio to
        an oracle that did not run) is null."""
        out = {"utility": self.utility, "utility_vs_oracle": self.utility_vs_oracle,
               "utility_vs_reference": self.utility_vs_reference,
               "ci95": list(self.ci95), "aoi_s": self.aoi_s,
               "completion_rate": self.completion_rate,
               "energy_variance": self.energy_variance, "seeds": self.seeds,
               "gap_closed": self.gap_closed, "decision_ms_median": self.decision_ms_median}
        if not np.isnan(self.margin_vs_baseline):
            out["margin_vs_decoder_only"] = self.margin_vs_baseline
            out["margin_ci95"] = list(self.margin_ci95)
        return {k: None if isinstance(v, float) and np.isnan(v) else v for k, v in out.items()}


def summarise(results: Mapping[str, list[Scores]], seed: int = 0, resamples: int = 2000,
              reference: str = "oracle", baseline: str | None = None) -> dict[str, Summary]:
    """Means, fraction of the reference's utility and its 95 % interval for each method;
    with a `baseline` (a method without learning), each other method's margin over it.

    Intervals: Student t over training seeds where a method has several, else a bootstrap
    over the states whose draws are shared by every method, so differences are paired."""
    ref = results[reference][0].utility
    ref_mean = float(ref.mean())
    none_mean = float(results[reference][0].utility_none.mean())
    oracle_mean = float(results["oracle"][0].utility.mean()) if "oracle" in results else np.nan
    idx = np.random.default_rng(seed).integers(0, len(ref), size=(resamples, len(ref)))
    boot_ref = ref[idx].mean(1)

    def ratios(runs: list[Scores]) -> np.ndarray:
        return np.array([r.utility.mean() / ref_mean for r in runs])

    def quantiles(boot: np.ndarray) -> tuple[float, float]:
        return float(np.quantile(boot, 0.025)), float(np.quantile(boot, 0.975))

    def interval(runs: list[Scores]) -> tuple[float, float]:
        if len(runs) > 1:
            return t_interval(ratios(runs))
        return quantiles(runs[0].utility[idx].mean(1) / boot_ref)

    # Margins are in shares of the achievable gain, (U - U_base) / (U_ref - U_none): positive
    # means better whatever the sign of U (mean U is negative in large swarms, where a ratio
    # of means reads the wrong way round).
    span = ref_mean - none_mean
    boot_span = boot_ref - results[reference][0].utility_none[idx].mean(1)

    def margin_of(runs: list[Scores], base: list[Scores]) -> tuple[float, tuple[float, float]]:
        base_mean = np.mean([b.utility.mean() for b in base])
        per_run = np.array([(r.utility.mean() - base_mean) / span for r in runs])
        if len(runs) > 1:
            return float(per_run.mean()), t_interval(per_run)
        boot_base = np.mean([b.utility[idx].mean(1) for b in base], axis=0)
        # A resample in which the reference gains nothing over assigning nothing (a few
        # states, all of them trivial) has no share to give: it is left out of the interval.
        gains = boot_span != 0
        if not gains.any():
            return float(per_run[0]), (np.nan, np.nan)
        share = (runs[0].utility[idx[gains]].mean(1) - boot_base[gains]) / boot_span[gains]
        return float(per_run[0]), quantiles(share)

    out = {}
    for name, runs in results.items():
        margin, margin_ci = np.nan, (np.nan, np.nan)
        if baseline is not None and baseline in results and name != baseline:
            margin, margin_ci = margin_of(runs, results[baseline])
        out[name] = Summary(
            utility=float(np.mean([r.utility.mean() for r in runs])),
            utility_vs_oracle=float(np.mean([r.utility.mean() / oracle_mean for r in runs])),
            ci95=interval(runs),
            aoi_s=float(np.mean([r.aoi_s[r.completed].mean() if r.completed.any() else np.nan
                                 for r in runs])),
            completion_rate=float(np.mean([r.completed.mean() for r in runs])),
            energy_variance=float(np.mean([r.energy_variance.mean() for r in runs])),
            seeds=len(runs),
            gap_closed=float(np.mean([(r.utility.mean() - none_mean) / (ref_mean - none_mean)
                                      for r in runs])),
            utility_vs_reference=float(ratios(runs).mean()),
            decision_ms_median=float(1e3 * np.median(np.concatenate(
                [r.decision_s for r in runs]))),
            margin_vs_baseline=margin, margin_ci95=margin_ci)
    return out


def by_task_size(results: Mapping[str, list[Scores]], bins: int = 4
                 ) -> tuple[np.ndarray, dict[str, dict[str, np.ndarray]]]:
    """Fig. 8's data: AoI, completion rate and utility per task-size bin (bin centres, GB).

    Bins are quantiles of the sizes seen; a planned route has few distinct sizes, so bins
    that would be empty are dropped rather than averaged over nothing.
    """
    sizes = next(iter(results.values()))[0].task_gb  # the same states for every method
    edges = np.quantile(sizes, np.linspace(0, 1, bins + 1))
    which = np.clip(np.searchsorted(edges, sizes, side="right") - 1, 0, bins - 1)
    kept = [b for b in range(bins) if np.any(which == b)]
    which = np.searchsorted(kept, which)
    bins = len(kept)
    centres = np.array([sizes[which == b].mean() for b in range(bins)])
    table: dict[str, dict[str, np.ndarray]] = {}
    for name, runs in results.items():
        cols: dict[str, list[float]] = {"aoi_s": [], "completion_rate": [], "utility": []}
        for b in range(bins):
            m = which == b
            done = np.concatenate([r.completed[m] for r in runs])
            aoi = np.concatenate([r.aoi_s[m][r.completed[m]] for r in runs])
            cols["aoi_s"].append(float(aoi.mean()) if aoi.size else np.nan)
            cols["completion_rate"].append(float(done.mean()))
            cols["utility"].append(float(np.mean([r.utility[m].mean() for r in runs])))
        table[name] = {k: np.array(v) for k, v in cols.items()}
    return centres, table


def plot_task_size(results: Mapping[str, list[Scores]], path: Path) -> None:
    """Fig. 8: AoI, completion rate and utility versus task size, one line per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    centres, table = by_task_size(results)
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for ax, key, label in zip(axes, ("aoi_s", "completion_rate", "utility"),
                              ("AoI of completed tasks (s)", "task completion rate", "utility U"),
                              strict=True):
        for name, cols in table.items():
            ax.plot(centres, cols[key], marker="o", label=name)
        ax.set_xlabel("task size at the target (GB)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_curves(runs: Mapping[str, list[Path]], path: Path, title: str,
                column: str = "reward", window: int = 5, log: str | None = None,
                x: str = "episode") -> None:
    """Figs. 6 and 7: training curves, mean over seeds with a min-max band. Each run's `log`
    (default episodes.csv; the pure-RL set policy's is rl.csv) gives `column` against `x`;
    rows where `column` is not a number (rl.csv validates every fifth round) are skipped."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from policies.train import LOG_NAME, read_log

    name = log or LOG_NAME
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label, dirs in runs.items():
        logs = [read_log(d / name) for d in dirs if (d / name).exists()]
        curves = [np.array([(row[x], row[column]) for row in rows if np.isfinite(row[column])])
                  for rows in logs]
        curves = [c for c in curves if len(c) >= window]
        if not curves:
            continue
        length = min(len(c) for c in curves)
        kernel = np.ones(window) / window
        smooth = np.array([np.convolve(c[:length, 1], kernel, mode="valid") for c in curves])
        at = curves[0][window - 1:length, 0]
        ax.plot(at, smooth.mean(0), label=f"{label} ({len(curves)} runs)")
        ax.fill_between(at, smooth.min(0), smooth.max(0), alpha=0.2)
    ax.set_xlabel(x)
    ax.set_ylabel(column if window == 1 else f"{column} (moving mean of {window})")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    if ax.lines:
        ax.legend(fontsize=8)
    else:  # say so rather than draw an empty frame
        ax.text(0.5, 0.5, f"no training log with {window} or more rows of {column}",
                ha="center", va="center", transform=ax.transAxes)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
