"""`swarmctl bench decision`: how long one joint decision of a trained policy takes, and where.

`swarmctl bench policy` times freshly trained variants on one state; this times the policies a
swarm would fly with, on held-out states (each decided on a state object of its own, so
nothing a state keeps from an earlier call is reused), alternating the policies so that a
noisy host slows them alike.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import click
from rich.table import Table

from swarmctl.cli.console import make_console
from swarmctl.errors import UserError


@contextmanager
def actor_clock(actor: Any) -> Iterator[list[float]]:
    """Seconds of every actor forward call while inside, from the module's own hooks."""
    spent: list[float] = []
    started: list[float] = []
    pre = actor.register_forward_pre_hook(lambda *_: started.append(time.perf_counter()))
    post = actor.register_forward_hook(
        lambda *_: spent.append(time.perf_counter() - started.pop()))
    try:
        yield spent
    finally:
        pre.remove()
        post.remove()


def _decide(policy: Any, env: Any, seed: int, k: int) -> float:
    from policies.evaluate import state_seed

    observations, _ = env.reset(seed=state_seed(seed, k))
    t0 = time.perf_counter()
    policy.act(observations)
    return time.perf_counter() - t0


@click.command("decision")
@click.option("--policy", "names", multiple=True, default=("default", "maddpg"),
              show_default=True, help="Policies to time (names or directories), side by side.")
@click.option("--states", type=click.IntRange(1), default=100, show_default=True,
              help="Held-out states (those of `swarmctl eval`).")
@click.option("--repeats", type=click.IntRange(1), default=5, show_default=True,
              help="Passes over the states; the policies alternate pass by pass.")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True)
@click.option("--json", "as_json", is_flag=True)
def decision_bench(names: tuple[str, ...], states: int, repeats: int, seed: int,
                   as_json: bool) -> None:
    """Wall time of one joint decision (all agents, one thread): median and p90, and the
    actor's share of it."""
    from policies.torch_state import torch_settings
    from policies.train import EnvSpec

    spec = EnvSpec()
    with torch_settings(threads=1):
        rows = _measure(spec, names, states, repeats, seed)
    if as_json:
        click.echo(json.dumps({"states": states, "repeats": repeats, "seed": seed,
                               "n_uavs": spec.n_uavs, "model": spec.model,
                               "input_size": spec.input_size, "rows": rows}, indent=1))
        return
    table = Table(title=f"one joint decision, {states} held-out states x {repeats} passes, "
                        f"N = {spec.n_uavs}, {spec.model}-{spec.input_size}, one thread")
    for col in ("policy", "actor", "decoder", "median ms", "p90 ms", "actor ms", "rest ms",
                "actor calls"):
        table.add_column(col, justify="left" if col in ("policy", "actor", "decoder") else "right")
    for r in rows:
        table.add_row(r["policy"], r["actor"], r["decoder"], f"{r['median_ms']:.3f}",
                      f"{r['p90_ms']:.3f}", f"{r['actor_ms']:.3f}", f"{r['rest_ms']:.3f}",
                      f"{r['actor_calls']:.2f}")
    make_console(min_width=100).print(table)
    click.echo("actor ms: the actor's forward calls in a decision; rest ms: the rest of it "
               "(the decoder's look-ahead, features and masks); both medians over the states.")


def _measure(spec: Any, names: tuple[str, ...], states: int, repeats: int,
             seed: int) -> list[dict[str, Any]]:
    """One row per policy: its decisions timed alternating pass by pass, then its actor's
    share in a pass of its own."""
    import numpy as np

    from policies.checkpoint import load_policy, read_policy_meta

    env = spec.make()
    policies, configs = {}, {}
    for name in dict.fromkeys(names):
        try:
            configs[name] = read_policy_meta(name).config
            policies[name] = load_policy(name, env)
        except (FileNotFoundError, KeyError, ValueError, RuntimeError) as exc:
            raise UserError(f"--policy {name}: cannot load it ({exc})") from None
    for policy in policies.values():  # first calls build caches: not what a decision costs
        for k in range(min(states, 5)):
            _decide(policy, env, seed, k)
    totals: dict[str, list[float]] = {name: [] for name in policies}
    for _ in range(repeats):
        for name, policy in policies.items():
            totals[name] += [_decide(policy, env, seed, k) for k in range(states)]
    rows = []
    for name, policy in policies.items():
        config = configs[name]
        actor, rest, calls = [], [], 0
        with actor_clock(policy.actor) as spent:  # a pass of its own: hooks cost time too
            for k in range(states):
                total = _decide(policy, env, seed, k)
                actor.append(sum(spent))
                rest.append(total - actor[-1])
                calls += len(spent)
                spent.clear()
        ms = 1e3 * np.array(totals[name])
        rows.append({
            "policy": name,
            "actor": ("MLP" if config.actor == "mlp" else f"diffusion T={config.diffusion_steps}"),
            "decoder": config.decoder,
            "median_ms": float(np.median(ms)),
            "p90_ms": float(np.quantile(ms, 0.9)),
            "actor_ms": 1e3 * float(np.median(actor)),
            "rest_ms": 1e3 * float(np.median(rest)),
            "actor_calls": calls / states,
        })
    return rows


def register(app: click.Group, bench: click.Group) -> None:
    bench.add_command(decision_bench)
