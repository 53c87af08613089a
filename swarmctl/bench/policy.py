"""`swarmctl bench policy`: the ablation of T in {1, 2, 5, 10} against the MLP actor."""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, TypedDict

import click
from rich.table import Table

from swarmctl.console import make_console

if TYPE_CHECKING:
    import numpy as np

    from policies.actors import ActorKind
    from policies.policy import Policy

VARIANTS: tuple[tuple[ActorKind, int], ...] = (
    ("mlp", 0), ("diffusion", 1), ("diffusion", 2), ("diffusion", 5), ("diffusion", 10))


class AblationRow(TypedDict):
    actor: str
    utility: float
    utility_vs_oracle: float
    gap_closed: float
    update_ms: float | None
    decision_ms: float


def decision_ms(policy: Policy, observations: Mapping[str, np.ndarray], repeats: int) -> float:
    """Median wall time of one joint decision (all agents' actions) on one thread."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        policy.act(observations)
        times.append(time.perf_counter() - t0)
    return 1e3 * sorted(times)[len(times) // 2]


@click.command("policy")
@click.option("--episodes", type=click.IntRange(1), default=5, show_default=True,
              help="Training episodes per variant (200 steps each).")
@click.option("--states", type=click.IntRange(2), default=50, show_default=True,
              help="Held-out states for the end-of-training utility.")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True)
@click.option("--expert", type=click.Choice(["none", "oracle"]), default="oracle",
              show_default=True, help="As `swarmctl train --expert`.")
@click.option("--json", "as_json", is_flag=True)
def policy_bench(episodes: int, states: int, seed: int, expert: str, as_json: bool) -> None:
    """Utility vs the oracle after training, ms per update and per decision, per actor."""
    import numpy as np

    from policies.baselines import OraclePolicy
    from policies.checkpoint import load_policy
    from policies.evaluate import score_states, summarise
    from policies.maddpg import MADDPGConfig, default_decoder
    from policies.torch_state import torch_settings
    from policies.train import EnvSpec, read_log, train

    spec = EnvSpec()
    rows: list[AblationRow] = []
    with tempfile.TemporaryDirectory() as tmp:
        for actor, steps in VARIANTS:
            out = Path(tmp) / f"{actor}-{steps}"
            config = MADDPGConfig(actor=actor, diffusion_steps=max(steps, 1), expert=expert,
                                  decoder=default_decoder(expert))
            train(spec.make, config, episodes, seed, out, algo=actor)
            log = read_log(out / "episodes.csv")
            with torch_settings(threads=1):  # decisions are timed on one thread
                env = spec.make()
                policy = load_policy(out, env)
                observations, _ = env.reset(seed=seed)
                ms = decision_ms(policy, observations, 200)
                scores = score_states({"policy": [policy.bound],
                                       "oracle": [OraclePolicy]}, spec, states, seed)
            summary = summarise(scores, seed)["policy"]
            update = [r["update_ms"] for r in log if not np.isnan(r["update_ms"])]
            rows.append({"actor": "MLP" if actor == "mlp" else f"diffusion T={steps}",
                         "utility": summary.utility,
                         "utility_vs_oracle": summary.utility_vs_oracle,
                         "gap_closed": summary.gap_closed,
                         "update_ms": float(np.mean(update)) if update else None,
                         "decision_ms": ms})
    if as_json:
        click.echo(json.dumps({"episodes": episodes, "states": states, "seed": seed,
                               "expert": expert, "rows": rows}, indent=1))
        return
    table = Table(title=f"actor ablation: {episodes} episodes of training (expert {expert}), "
                        f"{states} held-out states, N = {spec.n_uavs}, "
                        f"{spec.model}-{spec.input_size}")
    for col in ("actor", "utility", "vs oracle", "gap closed", "ms/update", "ms/decision"):
        table.add_column(col, justify="left" if col == "actor" else "right")
    for r in rows:
        table.add_row(r["actor"], f"{r['utility']:.4f}", f"{100 * r['utility_vs_oracle']:.1f} %",
                      f"{100 * r['gap_closed']:.1f} %",
                      "-" if r["update_ms"] is None else f"{r['update_ms']:.1f}",
                      f"{r['decision_ms']:.3f}")
    make_console(min_width=90).print(table)


def register(app: click.Group, bench: click.Group) -> None:
    bench.add_command(policy_bench)
