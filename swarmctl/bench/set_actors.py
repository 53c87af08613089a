"""`swarmctl bench set-actors`: the any-swarm scorers against each other, over training seeds.

Issue 14 asks whether the diffusion scorer beats the MLP one and how T matters, paired and over
several training seeds, and whether the paper's claim that the diffusion actor generalises
better holds. So every configuration's seeds decide the same held-out states at each N (sizes
inside the training mix and sizes outside it), and each is compared with the MLP scorer of the
same seed index on the same states. Intervals are Student t over the training seeds: the
spread between trainings is what a user re-running the command would see.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click
from rich.table import Table

from swarmctl.console import make_console
from swarmctl.errors import UserError

if TYPE_CHECKING:
    from policies.evaluate import PolicyFactory

MLP = "mlp"


def config_label(meta: dict[str, Any]) -> str:
    """`mlp`, or `T=5` for a diffusion scorer with 5 denoising steps."""
    config = meta["config"]
    return MLP if config["actor"] == "mlp" else f"T={config['diffusion_steps']}"


def find_configs(runs: Path) -> dict[str, list[Path]]:
    """label -> its seeds' policy directories, from RUNS/<any name>/seed-*/."""
    from policies.set_actor import set_policy_meta

    found: dict[str, list[Path]] = {}
    for directory in sorted(runs.glob("*/seed-*")):
        try:
            label = config_label(set_policy_meta(directory))
        except ValueError:
            continue
        found.setdefault(label, []).append(directory)
    if MLP not in found:
        raise UserError(f"--runs {runs}: no MLP set policy under */seed-*/ to pair against")
    return dict(sorted(found.items(), key=lambda kv: (kv[0] != MLP, len(kv[0]), kv[0])))


def measure(configs: dict[str, list[Path]], n_uavs: int, model: tuple[str, int], states: int,
            seed: int) -> list[dict[str, Any]]:
    """One row per configuration at this N: gain (shares of the reference's gain over assigning
    nothing: the oracle's where it runs, else `decoder-only`'s), margin over `decoder-only`
    and difference from the MLP scorer, each with its t interval over seeds."""
    import numpy as np

    from policies.baselines import BASELINES
    from policies.evaluate import score_states, t_interval
    from policies.oracle import ORACLE_MAX_UAVS
    from policies.set_actor import load_set_policy
    from policies.train import EnvSpec

    reference = "oracle" if n_uavs <= ORACLE_MAX_UAVS else "decoder-only"
    factories: dict[str, list[PolicyFactory]] = {
        label: [load_set_policy(d).bound for d in dirs] for label, dirs in configs.items()}
    factories["decoder-only"] = [BASELINES["decoder-only"]]
    if reference == "oracle":
        factories["oracle"] = [BASELINES["oracle"]]
    spec = EnvSpec(n_uavs=n_uavs, model=model[0], input_size=model[1])
    results = score_states(factories, spec, states, seed)
    ref = results[reference][0]
    span = float(ref.utility.mean() - ref.utility_none.mean())
    base = float(results["decoder-only"][0].utility.mean())

    def interval(values: np.ndarray) -> list[float]:
        return list(t_interval(values)) if len(values) > 1 else [float("nan")] * 2

    mlp = [r.utility.mean() for r in results[MLP]]
    rows = []
    for label in configs:
        means = np.array([r.utility.mean() for r in results[label]])
        gain = (means - ref.utility_none.mean()) / span
        margin = (means - base) / span
        paired = min(len(means), len(mlp))
        vs_mlp = (means[:paired] - np.array(mlp[:paired])) / span
        rows.append({
            "config": label, "n_uavs": n_uavs, "seeds": len(means), "reference": reference,
            "gain": float(gain.mean()), "gain_ci95": interval(gain),
            "margin_vs_decoder_only": float(margin.mean()), "margin_ci95": interval(margin),
            "vs_mlp": None if label == MLP else float(vs_mlp.mean()),
            "vs_mlp_ci95": None if label == MLP else interval(vs_mlp),
            "decision_ms_median": float(1e3 * np.median(np.concatenate(
                [r.decision_s for r in results[label]])))})
    return rows


def _pm(value: float | None, ci: list[float] | None, scale: float = 100.0) -> str:
    if value is None or ci is None:
        return "-"
    if ci[0] != ci[0]:  # one seed: no interval
        return f"{scale * value:+.2f}"
    return f"{scale * value:+.2f} ({scale * ci[0]:+.2f}, {scale * ci[1]:+.2f})"


@click.command("set-actors")
@click.option("--runs", type=click.Path(exists=True, file_okay=False, path_type=Path),
              required=True, help="Holds one directory per configuration, each with seed-*/ "
              "policies from `swarmctl train-set` (one of them an MLP scorer).")
@click.option("--uavs", default="6,9,12,20,40", show_default=True,
              help="Swarm sizes, comma-separated; sizes outside the training mix test "
              "generalisation.")
@click.option("--model", "model_name", default="yolov5s-640", show_default=True)
@click.option("--states", type=click.IntRange(2), default=100, show_default=True)
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True,
              help="Held-out state seed (`swarmctl eval --seed`).")
@click.option("--json", "as_json", is_flag=True)
def set_actor_bench(runs: Path, uavs: str, model_name: str, states: int, seed: int,
                    as_json: bool) -> None:
    """Diffusion (each T) against MLP scorers, paired on held-out states, over seeds."""
    from policies.torch_state import torch_settings
    from swarmctl.cli.eval import parse_model

    try:
        sizes = [int(n) for n in uavs.split(",")]
    except ValueError:
        raise UserError(f"--uavs {uavs!r}: comma-separated swarm sizes") from None
    if any(n < 2 for n in sizes):
        raise UserError("--uavs: a swarm has at least 2 vehicles")
    model = parse_model(model_name)
    configs = find_configs(runs)
    with torch_settings(threads=1):
        rows = [row for n in sizes for row in measure(configs, n, model, states, seed)]
    if as_json:
        click.echo(json.dumps({"runs": str(runs), "model": model_name, "states": states,
                               "seed": seed, "rows": rows}, indent=1))
        return
    table = Table(title=f"set scorers over training seeds, {model_name}, {states} held-out "
                        f"states (seed {seed}); points of the reference's gain, t 95 %")
    for col in ("N", "config", "seeds", "reference", "gain", "vs decoder-only", "vs MLP",
                "ms"):
        table.add_column(col, justify="left" if col in ("config", "reference") else "right")
    for r in rows:
        table.add_row(str(r["n_uavs"]), r["config"], str(r["seeds"]), r["reference"],
                      _pm(r["gain"], r["gain_ci95"]),
                      _pm(r["margin_vs_decoder_only"], r["margin_ci95"]),
                      _pm(r["vs_mlp"], r["vs_mlp_ci95"]), f"{r['decision_ms_median']:.2f}")
    make_console().print(table)


def register(app: click.Group, bench: click.Group) -> None:
    bench.add_command(set_actor_bench)
