"""`swarmctl eval`: every method against the oracle on held-out states, table/JSON and plots."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click
from rich.console import Console
from rich.table import Table

from swarmctl.errors import UserError

LEARNED = ("gdm-maddpg", "maddpg", "maddpg-pp")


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


def learned_factory(directory: Path) -> Any:
    from policies.checkpoint import load_policy

    policy = load_policy(directory)
    return policy.bound


@click.command("eval")
@click.option("--policy", "policy", default="default", show_default=True,
              help="GDM-MADDPG policy: a training --out directory, or 'default' (shipped).")
@click.option("--maddpg", "maddpg", default="maddpg", show_default=True,
              help="MADDPG (MLP actor) policy directory, or the shipped one.")
@click.option("--maddpg-pp", "maddpg_pp", default="maddpg-pp", show_default=True,
              help="MADDPG with path planning: policy directory, or the shipped one.")
@click.option("--against", default="all", show_default=True,
              help="'all' or a comma list of: gdm-maddpg, maddpg, maddpg-pp, greedy, best-single "
                   "(the oracle is always included).")
@click.option("--mission", type=click.Path(path_type=Path), default=None,
              help="Draw states from this mission's planned route instead of random routes.")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True)
@click.option("--states", type=click.IntRange(2), default=200, show_default=True)
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
@click.option("--out", type=click.Path(path_type=Path), required=True)
def eval_cmd(policy: str, maddpg: str, maddpg_pp: str, against: str, mission: Path | None,
             seed: int, states: int, as_json: bool, out: Path) -> None:
    """Mean utility as a fraction of the oracle's, AoI, completion rate, energy variance."""
    from dataclasses import replace

    from policies.baselines import BASELINES
    from policies.checkpoint import read_policy_meta
    from policies.evaluate import METHODS, plot_curves, plot_task_size, score_states, summarise
    from policies.train import EnvSpec

    wanted = list(METHODS) if against == "all" else [m.strip() for m in against.split(",")]
    unknown = [m for m in wanted if m not in METHODS]
    if unknown:
        raise UserError(f"--against: unknown method(s) {', '.join(unknown)}; "
                        f"known: {', '.join(METHODS)}")
    wanted = [m for m in METHODS if m in wanted or m == "oracle"]
    sources = {"gdm-maddpg": policy, "maddpg": maddpg, "maddpg-pp": maddpg_pp}
    dirs = {m: policy_dirs(sources[m]) for m in wanted if m in LEARNED}
    first = next(iter(dirs.values()), None)
    try:
        spec = EnvSpec.from_dict(read_policy_meta(first[0]).env) if first else EnvSpec()
    except (FileNotFoundError, KeyError, ValueError) as exc:
        raise UserError(f"{first[0] if first else ''}: unreadable policy.json ({exc})") from None
    spec = replace(spec, route=None)
    if mission is not None:
        from swarmctl.cli.train import planned_route

        n_uavs, route = planned_route(mission)
        spec = replace(spec, n_uavs=n_uavs, route=route)
    experts: dict[str, str] = {}
    for name, ds in dirs.items():
        for d in ds:
            meta = read_policy_meta(d)
            experts[name] = experts.get(name, meta.config.expert)
            if meta.config.expert != experts[name]:
                raise UserError(f"{name}: its seeds were trained with different --expert "
                                f"settings; evaluate them apart")
            if len(meta.agents) != spec.n_uavs or meta.env.get("model") != spec.model:
                raise UserError(f"{name} policy {d} was trained for N={len(meta.agents)}, "
                                f"{meta.env.get('model')}; this evaluation is N={spec.n_uavs}, "
                                f"{spec.model}")
    factories = {m: ([learned_factory(d) for d in dirs[m]] if m in LEARNED else [BASELINES[m]])
                 for m in wanted}
    results = score_states(factories, spec, states, seed)
    summary = summarise(results, seed)
    report = {"states": states, "seed": seed, "n_uavs": spec.n_uavs,
              "model": f"{spec.model}-{spec.input_size}",
              "routes": "planned" if mission is not None else "random",
              "methods": {m: {**s.to_dict(), **({"expert": experts[m]} if m in experts else {})}
                          for m, s in summary.items()}}
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "eval.json").write_text(json.dumps(report, indent=1) + "\n")
        plot_task_size(results, out / "fig8_task_size.png")
        curves = {m: ds for m, ds in dirs.items() if any((d / "episodes.csv").exists()
                                                         for d in ds)}
        if curves:
            plot_curves(curves, out / "fig6_training.png", "training reward (Fig. 6b)")
    except OSError as exc:
        raise UserError(f"{out}: cannot write results ({exc.strerror or exc})") from None
    if as_json:
        click.echo(json.dumps(report, indent=1))
        return
    table = Table(title=f"{states} held-out states, N = {spec.n_uavs}, {report['model']}, "
                        f"{report['routes']} routes, seed {seed}")
    for col in ("method", "expert", "utility", "vs oracle", "95% CI", "gap closed", "AoI s",
                "completion", "energy var", "seeds"):
        table.add_column(col, justify="left" if col == "method" else "right")
    for m, s in summary.items():
        table.add_row(m, experts.get(m, "-"), f"{s.utility:.4f}",
                      f"{100 * s.utility_vs_oracle:.1f} %",
                      f"{100 * s.ci95[0]:.1f}-{100 * s.ci95[1]:.1f} %",
                      f"{100 * s.gap_closed:.1f} %", f"{s.aoi_s:.4f}",
                      f"{100 * s.completion_rate:.1f} %", f"{s.energy_variance:.2e}",
                      str(s.seeds))
    console = Console(width=max(Console().width, 132))
    console.print(table)
    console.print(f"wrote {out / 'eval.json'} and plots in {out}", highlight=False)


def register(app: click.Group, bench: click.Group) -> None:
    app.add_command(eval_cmd)
