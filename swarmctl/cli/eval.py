"""`swarmctl eval`: every method against the oracle on held-out states, table/JSON and plots."""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypedDict

import click
import numpy as np
from rich.markup import escape
from rich.table import Table

from swarmctl.console import make_console
from swarmctl.errors import UserError

if TYPE_CHECKING:
    from policies.evaluate import PolicyFactory, Scores, Summary
    from policies.train import EnvSpec

ANY_SWARM = ("gdm-set", "mlp-set", "gdm-set-rl", "mlp-set-rl")
LEARNED = ("gdm-maddpg", "gdm-maddpg-rl", "maddpg", "maddpg-pp", *ANY_SWARM)
"""Learned methods whose policies serve any N and DNN (`policies.set_actor`)."""
SEARCHES = ("search", "search-100x")
METHOD_NAMES = ("gdm-maddpg", "gdm-maddpg-rl", "maddpg", "maddpg-pp", "gdm-set", "mlp-set",
                "gdm-set-rl", "mlp-set-rl", "greedy", "best-single", "decoder-only", "set-prior",
                "search", "search-100x", "oracle")
"""`policies.evaluate.METHODS`, restated for the help text without importing torch."""


def policy_dirs(name: str | Path) -> list[Path]:
    """A policy directory, or one per training seed (`seed-*/`) when it holds several."""
    from policies.checkpoint import POLICY_META, resolve_policy_dir

    root = resolve_policy_dir(name)
    if (root / POLICY_META).exists():
        return [root]
    seeds = sorted(d for d in root.glob("seed-*") if (d / POLICY_META).exists())
    if not seeds:
        raise UserError(f"--policy {name}: no policy.json in {root} or its seed-*/ directories")
    return seeds


class EvalReport(TypedDict):
    """eval.json."""

    states: int
    seed: int
    n_uavs: int
    model: str
    routes: str
    reference: str
    search_budget_ms: float | None
    methods: dict[str, dict[str, Any]]
    """Per method: `Summary.to_dict()`, and the expert it learnt from."""
    unavailable: dict[str, str]


def learned_factory(directory: Path) -> PolicyFactory:
    from policies.checkpoint import load_policy
    from policies.set_actor import is_set_policy, load_set_policy

    policy = load_set_policy(directory) if is_set_policy(directory) else load_policy(directory)
    return policy.bound


def parse_model(text: str) -> tuple[str, int]:
    """`NAME-SIZE` (as `swarmctl train --model`) or `NAME` alone, for its first profile
    (YOLOv5s: 640) -> (name, input size)."""
    from policies.profile import PROFILE_DIR
    from swarmctl.cli.train import model_option

    if "-" in text:
        return model_option(text)
    sizes = sorted(int(f.stem.rsplit("-", 1)[1]) for f in PROFILE_DIR.glob(f"{text}-*.json"))
    if not sizes:
        known = sorted(p.stem for p in PROFILE_DIR.glob("*.json"))
        raise UserError(f"--model {text!r}: no profile; known: {', '.join(known)}")
    return text, 640 if 640 in sizes else sizes[0]


@click.command("eval")
@click.option("--policy", "policy", default="default", show_default=True,
              help="GDM-MADDPG policy: a training --out directory, or 'default' (shipped).")
@click.option("--rl-policy", "rl_policy", default="gdm-maddpg-rl", show_default=True,
              help="GDM-MADDPG trained by pure RL (no expert): directory or the shipped one.")
@click.option("--maddpg", "maddpg", default="maddpg", show_default=True,
              help="MADDPG (MLP actor) policy directory, or the shipped one.")
@click.option("--maddpg-pp", "maddpg_pp", default="maddpg-pp", show_default=True,
              help="MADDPG with path planning: policy directory, or the shipped one.")
@click.option("--set-policy", "set_policy", default="gdm-set", show_default=True,
              help="The any-swarm GDM policy (swarmctl train-set): directory or the shipped one.")
@click.option("--mlp-set-policy", "mlp_set_policy", default="mlp-set", show_default=True,
              help="The any-swarm policy with an MLP scorer: directory or the shipped one.")
@click.option("--set-rl-policy", "set_rl_policy", default="gdm-set-rl", show_default=True,
              help="The any-swarm GDM policy learnt by reward alone (train-set --algo "
                   "gdm-set-rl): directory or the shipped one.")
@click.option("--mlp-set-rl-policy", "mlp_set_rl_policy", default="mlp-set-rl",
              show_default=True, help="The same with an MLP scorer.")
@click.option("--against", default="all", show_default=True,
              help=f"'all' or a comma list of: {', '.join(METHOD_NAMES)} (the reference is "
                   "always included: the oracle up to N = 12, else search-100x).")
@click.option("--uavs", type=click.IntRange(2, 64), default=None,
              help="Swarm size N of the states. [default: the GDM-MADDPG policy's]")
@click.option("--model", "model_name", default=None, metavar="NAME[-SIZE]",
              help="DNN of the tasks, e.g. yolov5s-640, alexnet. [default: the policy's]")
@click.option("--search-ms", type=click.FloatRange(min=0.0, min_open=True), default=None,
              help="Budget per decision of `search` (search-100x: 100x it). [default: the "
                   "median decision time in this run of the policy `swarmctl run --policy "
                   "auto` flies at this N, else 2 ms]")
@click.option("--mission", type=click.Path(path_type=Path), default=None,
              help="Draw states from this mission's planned route instead of random routes.")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True)
@click.option("--states", type=click.IntRange(2), default=200, show_default=True)
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
@click.option("--out", type=click.Path(path_type=Path), required=True)
def eval_cmd(policy: str, rl_policy: str, maddpg: str, maddpg_pp: str, set_policy: str,
             mlp_set_policy: str, set_rl_policy: str, mlp_set_rl_policy: str, against: str,
             uavs: int | None, model_name: str | None, search_ms: float | None,
             mission: Path | None, seed: int, states: int, as_json: bool, out: Path) -> None:
    """Every method on the same held-out states: mean utility as a fraction of the
    reference's, its interval, AoI, completion rate, energy variance, decision time, and the
    margin of each method over the decoder without learned weights."""
    from dataclasses import replace

    from policies.checkpoint import read_policy_meta
    from policies.evaluate import METHODS, plot_curves, plot_task_size, summarise
    from policies.oracle import ORACLE_MAX_UAVS
    from policies.train import EnvSpec
    from swarmctl.cli.train_set import RL_LOG_NAME

    wanted = list(METHODS) if against == "all" else [m.strip() for m in against.split(",")]
    unknown = [m for m in wanted if m not in METHODS]
    if unknown:
        raise UserError(f"--against: unknown method(s) {', '.join(unknown)}; "
                        f"known: {', '.join(METHODS)}")
    sources = {"gdm-maddpg": policy, "gdm-maddpg-rl": rl_policy, "maddpg": maddpg,
               "maddpg-pp": maddpg_pp, "gdm-set": set_policy, "mlp-set": mlp_set_policy,
               "gdm-set-rl": set_rl_policy, "mlp-set-rl": mlp_set_rl_policy}
    unavailable: dict[str, str] = {}
    dirs: dict[str, list[Path]] = {}
    for m in (m for m in METHODS if m in wanted and m in LEARNED):
        try:
            dirs[m] = policy_dirs(sources[m])
        except UserError as exc:
            if against != "all" or m not in ANY_SWARM:
                raise
            unavailable[m] = str(exc)
    first = next((ds for m, ds in dirs.items() if m not in ANY_SWARM), None)
    try:
        spec = EnvSpec.from_dict(read_policy_meta(first[0]).env) if first else EnvSpec()
    except (FileNotFoundError, KeyError, ValueError) as exc:
        raise UserError(f"{first[0] if first else ''}: unreadable policy.json ({exc})") from None
    spec = replace(spec, route=None)
    if uavs is not None:
        spec = replace(spec, n_uavs=uavs)
    if model_name is not None:
        name, size = parse_model(model_name)
        spec = replace(spec, model=name, input_size=size)
    if mission is not None:
        from swarmctl.cli.train import planned_route

        n_uavs, route = planned_route(mission)
        spec = replace(spec, n_uavs=n_uavs, route=route)
    reference = "oracle" if spec.n_uavs <= ORACLE_MAX_UAVS else "search-100x"
    if spec.n_uavs > ORACLE_MAX_UAVS and "oracle" in wanted:
        unavailable["oracle"] = (f"N = {spec.n_uavs} is beyond the exact oracle's reach "
                                 f"(run up to N = {ORACLE_MAX_UAVS})")
    experts: dict[str, str] = {}
    for name, ds in list(dirs.items()):
        if name in ANY_SWARM:
            experts[name] = "none" if name.endswith("-rl") else "teacher"
            continue
        for d in ds:
            meta = read_policy_meta(d)
            experts[name] = experts.get(name, meta.config.expert)
            if meta.config.expert != experts[name]:
                raise UserError(f"{name}: its seeds were trained with different --expert "
                                f"settings; evaluate them apart")
            trained = (len(meta.agents), meta.env.get("model"), meta.env.get("input_size"))
            if trained != (spec.n_uavs, spec.model, spec.input_size):
                why = (f"{name} policy {d} was trained for N={trained[0]}, {trained[1]}@"
                       f"{trained[2]}; this evaluation is N={spec.n_uavs}, "
                       f"{spec.model}@{spec.input_size}")
                if against != "all":
                    raise UserError(why)
                unavailable[name] = why
                experts.pop(name)
                del dirs[name]
                break
    wanted = [m for m in METHODS
              if (m in wanted or m == reference) and m not in unavailable]
    results, budget_s = _score(wanted, dirs, spec, states, seed, search_ms)
    summary = summarise(results, seed, reference=reference,
                        baseline="decoder-only" if "decoder-only" in results else None)
    report: EvalReport = {"states": states, "seed": seed, "n_uavs": spec.n_uavs,
              "model": f"{spec.model}-{spec.input_size}",
              "routes": "planned" if mission is not None else "random",
              "reference": reference,
              "search_budget_ms": None if budget_s is None else 1e3 * budget_s,
              "methods": {m: {**s.to_dict(), **({"expert": experts[m]} if m in experts else {})}
                          for m, s in summary.items()},
              "unavailable": unavailable}
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "eval.json").write_text(json.dumps(report, indent=1) + "\n")
        plot_task_size(results, out / "fig8_task_size.png")
        curves = {m: ds for m, ds in dirs.items() if any((d / "episodes.csv").exists()
                                                         for d in ds)}
        if curves:
            plot_curves(curves, out / "fig6_training.png", "training reward (Fig. 6b)")
        rl = {m: ds for m, ds in dirs.items() if any((d / RL_LOG_NAME).exists() for d in ds)}
        if rl:
            plot_curves(rl, out / "fig6_set_rl.png", "pure RL: the arg-max policy's gain over "
                        "assigning nothing, validation states", column="validation_gain",
                        window=1, log=RL_LOG_NAME, x="round")
    except OSError as exc:
        raise UserError(f"{out}: cannot write results ({exc.strerror or exc})") from None
    if as_json:
        click.echo(json.dumps(report, indent=1))
        return
    _print_table(report, summary, experts, out)


def _score(wanted: list[str], dirs: dict[str, list[Path]], spec: EnvSpec, states: int,
           seed: int, search_ms: float | None) -> tuple[dict[str, list[Scores]], float | None]:
    """Every wanted method's scores on one thread; the searches last, since their budget is
    the measured decision time of the policy `swarmctl run --policy auto` flies at this N
    (`_auto_policy`) unless `search_ms` gives it."""
    from policies.baselines import BASELINES, SearchPolicy
    from policies.evaluate import METHODS, score_states
    from policies.search import DEFAULT_BUDGET_S
    from policies.torch_state import torch_settings

    first: dict[str, list[PolicyFactory]] = {
        m: ([learned_factory(d) for d in dirs[m]] if m in LEARNED else [BASELINES[m]])
        for m in wanted if m not in SEARCHES}
    with torch_settings(threads=1):  # decisions are timed on one CPU thread
        results = score_states(first, spec, states, seed)
        searches = [m for m in wanted if m in SEARCHES]
        if not searches:
            return results, None
        if search_ms is not None:
            budget_s = search_ms / 1e3
        elif (timed := _auto_policy(results, spec.n_uavs)) is not None:
            budget_s = float(np.median(np.concatenate([r.decision_s for r in results[timed]])))
        else:
            budget_s = DEFAULT_BUDGET_S
        factor = {"search": 1.0, "search-100x": 100.0}
        results.update(score_states(
            {m: [functools.partial(SearchPolicy, budget_s=factor[m] * budget_s)]
             for m in searches},
            spec, states, seed))
    return {m: results[m] for m in METHODS if m in results}, budget_s


def _auto_policy(results: Mapping[str, list[Scores]], n_uavs: int) -> str | None:
    """The scored method `--policy auto` would decide with at this N: the fixed-size
    GDM-MADDPG where one was trained for the swarm, else the any-swarm policy it takes."""
    from swarmctl.dnn.setup import any_swarm_policy

    if "gdm-maddpg" in results:
        return "gdm-maddpg"
    chosen = any_swarm_policy(n_uavs)
    return chosen if chosen in results else None


def _print_table(report: EvalReport, summary: Mapping[str, Summary], experts: dict[str, str],
                 out: Path) -> None:
    ref = report["reference"]
    table = Table(title=f"{report['states']} held-out states, N = {report['n_uavs']}, "
                        f"{report['model']}, {report['routes']} routes, seed {report['seed']}; "
                        f"reference {ref}")
    for col in ("method", "expert", "utility", f"vs {ref}", "95% CI", "vs decoder-only",
                "gap closed", "AoI s", "completion", "decide ms", "seeds"):
        table.add_column(col, justify="left" if col == "method" else "right")
    for m, s in summary.items():
        margin = ("-" if np.isnan(s.margin_vs_baseline) else
                  f"{100 * s.margin_vs_baseline:+.1f} ({100 * s.margin_ci95[0]:+.1f}, "
                  f"{100 * s.margin_ci95[1]:+.1f})")
        table.add_row(m, experts.get(m, "-"), f"{s.utility:.4f}",
                      f"{100 * s.utility_vs_reference:.1f} %",
                      f"{100 * s.ci95[0]:.1f}-{100 * s.ci95[1]:.1f} %", margin,
                      f"{100 * s.gap_closed:.1f} %", f"{s.aoi_s:.4f}",
                      f"{100 * s.completion_rate:.1f} %", f"{s.decision_ms_median:.2f}",
                      str(s.seeds))
    console = make_console(min_width=150)
    console.print(table)
    if report["search_budget_ms"] is not None:
        console.print(f"search: {report['search_budget_ms']:.2f} ms a decision, search-100x: "
                      f"100x that", highlight=False)
    for m, why in report["unavailable"].items():
        console.print(f"[yellow]{m} not evaluated[/]: {escape(why)}", highlight=False)
    console.print(f"wrote {out / 'eval.json'} and plots in {out}", highlight=False)


def register(app: click.Group, bench: click.Group) -> None:
    app.add_command(eval_cmd)
