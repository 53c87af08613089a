"""`swarmctl bench decision`: how long one joint decision of a trained policy takes, and where.

`swarmctl bench policy` times freshly trained variants on one state; this times the policies a
swarm would fly with, on held-out states (each decided on a state object of its own, so
nothing a state keeps from an earlier call is reused), alternating the policies so that a
noisy host slows them alike. At N = 9 the fixed-size policies; at any N the any-swarm ones
(issue 14's budgets: 2 ms at N = 32, 5 ms at N = 64).
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, TypedDict

import click
from rich.table import Table

from swarmctl.console import make_console
from swarmctl.errors import UserError

if TYPE_CHECKING:  # torch loads with policies: the command imports them when it runs
    import numpy as np
    from torch import nn

    from policies.env.swarm_env import SwarmEnv
    from policies.policy import Policy
    from policies.runtime import ActorPolicy
    from policies.set_actor import SetPolicy
    from policies.train import EnvSpec


class PolicyKind(TypedDict):
    """How the table names a policy's actor and decoder."""

    actor: str
    decoder: str


class DecisionRow(PolicyKind):
    """One policy of `swarmctl bench decision`."""

    policy: str
    median_ms: float
    p90_ms: float
    actor_ms: float
    rest_ms: float
    actor_calls: float


@contextmanager
def actor_clock(actor: nn.Module) -> Iterator[list[float]]:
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


@contextmanager
def scorer_clock(policy: SetPolicy) -> Iterator[list[float]]:
    """Seconds of every scorer call of a set policy while inside: its scorer runs in numpy
    (`policies.set_numpy`), so there are no module hooks to read it by."""
    spent: list[float] = []
    inner = policy.forward

    def timed(tokens: np.ndarray) -> np.ndarray:
        started = time.perf_counter()
        out = inner(tokens)
        spent.append(time.perf_counter() - started)
        return out

    policy.forward = timed
    try:
        yield spent
    finally:
        policy.forward = inner


FIXED_SIZE = ("default", "maddpg")
ANY_SWARM = ("gdm-set", "gdm-set-rl", "mlp-set-rl")


def _decide(policy: Policy, env: SwarmEnv, seed: int, k: int) -> float:
    from policies.evaluate import state_seed

    observations, _ = env.reset(seed=state_seed(seed, k))
    t0 = time.perf_counter()
    policy.act(observations)
    return time.perf_counter() - t0


@click.command("decision")
@click.option("--policy", "names", multiple=True,
              help="Policies to time (names or directories), side by side. [default: "
                   f"{', '.join(FIXED_SIZE)} at N = 9, else {', '.join(ANY_SWARM)}]")
@click.option("--uavs", "n_uavs", type=click.IntRange(2, 64), default=9, show_default=True,
              help="Swarm size of the held-out states.")
@click.option("--states", type=click.IntRange(1), default=100, show_default=True,
              help="Held-out states (those of `swarmctl eval`).")
@click.option("--repeats", type=click.IntRange(1), default=5, show_default=True,
              help="Passes over the states; the policies alternate pass by pass.")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True)
@click.option("--json", "as_json", is_flag=True)
def decision_bench(names: tuple[str, ...], n_uavs: int, states: int, repeats: int, seed: int,
                   as_json: bool) -> None:
    """Wall time of one joint decision (all agents, one thread): median and p90, and the
    actor's share of it."""
    from policies.torch_state import torch_settings
    from policies.train import EnvSpec

    spec = EnvSpec(n_uavs=n_uavs)
    names = names or (FIXED_SIZE if n_uavs == EnvSpec().n_uavs else ANY_SWARM)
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


def _measure(spec: EnvSpec, names: tuple[str, ...], states: int, repeats: int,
             seed: int) -> list[DecisionRow]:
    """One row per policy: its decisions timed alternating pass by pass, then its actor's
    share in a pass of its own."""
    import numpy as np

    from policies.runtime import ActorPolicy

    env = spec.make()
    policies: dict[str, ActorPolicy | SetPolicy] = {}
    kinds: dict[str, PolicyKind] = {}
    for name in dict.fromkeys(names):
        try:
            policies[name], kinds[name] = _load(name, env)
        except (FileNotFoundError, KeyError, ValueError, RuntimeError) as exc:
            raise UserError(f"--policy {name}: cannot load it at N = {spec.n_uavs} "
                            f"({exc})") from None
    for policy in policies.values():  # first calls build caches: not what a decision costs
        for k in range(min(states, 5)):
            _decide(policy, env, seed, k)
    totals: dict[str, list[float]] = {name: [] for name in policies}
    for _ in range(repeats):
        for name, policy in policies.items():
            totals[name] += [_decide(policy, env, seed, k) for k in range(states)]
    rows: list[DecisionRow] = []
    for name, policy in policies.items():
        actor: list[float] = []
        rest: list[float] = []
        calls = 0
        clock = (actor_clock(policy.actor) if isinstance(policy, ActorPolicy)
                 else scorer_clock(policy))
        with clock as spent:  # a pass of its own: the clock costs time too
            for k in range(states):
                total = _decide(policy, env, seed, k)
                actor.append(sum(spent))
                rest.append(total - actor[-1])
                calls += len(spent)
                spent.clear()
        ms = 1e3 * np.array(totals[name])
        rows.append({
            "policy": name,
            **kinds[name],
            "median_ms": float(np.median(ms)),
            "p90_ms": float(np.quantile(ms, 0.9)),
            "actor_ms": 1e3 * float(np.median(actor)),
            "rest_ms": 1e3 * float(np.median(rest)),
            "actor_calls": calls / states,
        })
    return rows


def _load(name: str, env: SwarmEnv) -> tuple[ActorPolicy | SetPolicy, PolicyKind]:
    """The policy `name` deciding in `env`, and its actor and decoder as the table names them."""
    from policies.checkpoint import load_policy, read_policy_meta, resolve_policy_dir
    from policies.set_actor import is_set_policy, load_set_policy, set_policy_meta

    def actor(kind: str, steps: int) -> str:
        return "MLP" if kind == "mlp" else f"diffusion T={steps}"

    directory = resolve_policy_dir(name)
    if is_set_policy(directory):
        config = set_policy_meta(directory)["config"]
        return load_set_policy(directory).bound(env), {
            "actor": f"set {actor(config['actor'], config['diffusion_steps'])}",
            "decoder": "pipeline tokens"}
    meta = read_policy_meta(name)
    if len(meta.agents) != len(env.possible_agents):
        raise ValueError(f"a fixed-size policy of N = {len(meta.agents)}")
    fixed = meta.config
    return load_policy(name, env), {"actor": actor(fixed.actor, fixed.diffusion_steps),
                                    "decoder": fixed.decoder}


def register(app: click.Group, bench: click.Group) -> None:
    bench.add_command(decision_bench)
