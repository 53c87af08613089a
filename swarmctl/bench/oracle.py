"""`swarmctl bench oracle`: the exact oracle's speed, every baseline against it, env speed.

Three tables: oracle time per decision for N = 5, 8, 10 and each shipped model; mean utility,
AoI and completion rate of every baseline on seeded states of the default scenario (N = 9,
YOLOv5s at 640); and environment steps per second at N = 10. Times are wall clock and, since
the machines are shared, this process's CPU time beside it.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace
from typing import TYPE_CHECKING, NotRequired, TypedDict

import click
from rich.table import Table

from swarmctl.console import make_console
from swarmctl.errors import UserError

MODELS = (("alexnet", 224), ("vgg16", 224), ("yolov5s", 640), ("yolov5s", 320))
SWARM_SIZES = (5, 8, 10)

if TYPE_CHECKING:
    from policies.env import SwarmEnv


class TimingRow(TypedDict):
    model: str
    n_uavs: int
    blocks: int
    mean_ms: float
    p95_ms: float
    max_ms: float
    cpu_mean_ms: float


class GrowthRow(TypedDict):
    n_uavs: int
    blocks: int
    decisions: int
    median_ms: float
    max_ms: float
    table_mb: float


class BaselineRow(TypedDict):
    policy: str
    utility: float
    gap_to_oracle: float
    completion: float
    aoi_ms_completed: float | None
    decide_ms: float


class EnvSpeed(TypedDict):
    n_uavs: int
    steps: int
    steps_per_s: float
    us_per_step: float
    cpu_us_per_step: float


class OracleBench(TypedDict):
    """`swarmctl bench oracle --json`."""

    oracle_timing: list[TimingRow]
    baselines: list[BaselineRow]
    env: EnvSpeed
    states: int
    oracle_growth: NotRequired[list[GrowthRow]]


def _env(n_uavs: int | None = None, model: tuple[str, int] | None = None) -> SwarmEnv:
    from policies.env import EnvConfig, SwarmEnv

    config = EnvConfig()
    if n_uavs is not None:
        config = replace(config, system=replace(config.system, n_uavs=n_uavs))
    if model is not None:
        config = replace(config, models=(model,))
    return SwarmEnv(config)


def oracle_timing(n_decisions: int) -> list[TimingRow]:
    """Wall time of `StageTable.build` + `solve` per decision, per swarm size and model."""
    import numpy as np

    from policies.env import StageTable
    from policies.oracle import solve

    rows: list[TimingRow] = []
    for model in MODELS:
        for n in SWARM_SIZES:
            env = _env(n, model)
            times, cpu = [], []
            for seed in range(n_decisions):
                env.reset(seed=seed)
                start, start_cpu = time.perf_counter(), time.process_time()
                solve(StageTable.build(env.decision))
                times.append(time.perf_counter() - start)
                cpu.append(time.process_time() - start_cpu)
            ms = 1e3 * np.array(times)
            rows.append(
                {
                    "model": f"{model[0]}-{model[1]}",
                    "n_uavs": n,
                    "blocks": env.n_actions - 1,
                    "mean_ms": float(ms.mean()),
                    "p95_ms": float(np.percentile(ms, 95)),
                    "max_ms": float(ms.max()),
                    "cpu_mean_ms": float(1e3 * np.mean(cpu)),
                }
            )
    return rows


def oracle_growth(sizes: list[int], n_decisions: int) -> list[GrowthRow]:
    """The exact DP against N on YOLOv5s-640: wall time of table build + `solve`, and the
    size of its value table, (2, L+1, 2^(N-1)+1, N) float64, which is what ends it first."""
    import numpy as np

    from policies.env import StageTable
    from policies.evaluate import state_seed
    from policies.oracle import solve

    rows: list[GrowthRow] = []
    for n in sizes:
        env = _env(n, ("yolov5s", 640))
        times = []
        for k in range(n_decisions):
            env.reset(seed=state_seed(5, k))
            start = time.perf_counter()
            solve(StageTable.build(env.decision))
            times.append(time.perf_counter() - start)
        n_blocks = env.n_actions - 1
        rows.append({"n_uavs": n, "blocks": n_blocks, "decisions": n_decisions,
                     "median_ms": 1e3 * float(np.median(times)),
                     "max_ms": 1e3 * float(np.max(times)),
                     "table_mb": 2 * (n_blocks + 1) * ((1 << (n - 1)) + 1) * n * 8 / 1e6})
    return rows


def baselines_vs_oracle(n_states: int) -> list[BaselineRow]:
    """Each baseline's decision on the same seeded states, scored exactly."""
    import numpy as np

    from policies.baselines import BASELINES

    env = _env()
    scores: dict[str, list[tuple[float, float, bool, float]]] = {k: [] for k in BASELINES}
    for seed in range(n_states):
        obs, _ = env.reset(seed=seed)
        for name, make in BASELINES.items():
            start = time.perf_counter()
            actions = make(env).act(obs)
            took = time.perf_counter() - start
            out = env.evaluate(env.decode(actions))
            scores[name].append((out.utility, out.aoi_s, out.completed, took))
    oracle_u = np.array([s[0] for s in scores["oracle"]])
    rows: list[BaselineRow] = []
    for name, values in scores.items():
        u = np.array([v[0] for v in values])
        done = np.array([v[2] for v in values])
        aoi = np.array([v[1] for v in values])
        rows.append(
            {
                "policy": name,
                "utility": float(u.mean()),
                "gap_to_oracle": float((oracle_u - u).mean()),
                "completion": float(done.mean()),
                "aoi_ms_completed": float(1e3 * aoi[done].mean()) if done.any() else None,
                "decide_ms": float(1e3 * np.mean([v[3] for v in values])),
            }
        )
    return rows


def env_speed(n_steps: int) -> EnvSpeed:
    """Steps per second at N = 10 under uniform random actions (resets included)."""
    import numpy as np

    env = _env(10)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    actions = rng.integers(0, env.n_actions, size=(n_steps, 10))
    start, start_cpu = time.perf_counter(), time.process_time()
    for i in range(n_steps):
        if not env.agents:
            env.reset(seed=i)
        env.step({a: int(actions[i, k]) for k, a in enumerate(env.possible_agents)})
    took, took_cpu = time.perf_counter() - start, time.process_time() - start_cpu
    return {
        "n_uavs": 10,
        "steps": n_steps,
        "steps_per_s": n_steps / took,
        "us_per_step": 1e6 * took / n_steps,
        "cpu_us_per_step": 1e6 * took_cpu / n_steps,
    }


@click.command("oracle")
@click.option(
    "--states",
    type=int,
    default=200,
    show_default=True,
    help="Seeded states the baselines are compared on.",
)
@click.option(
    "--timing",
    type=int,
    default=20,
    show_default=True,
    help="Decisions timed per swarm size and model.",
)
@click.option("--steps", type=int, default=5000, show_default=True, help="Environment steps timed.")
@click.option("--growth", default="", metavar="N,N,...",
              help="Also time the exact DP at these swarm sizes (YOLOv5s-640), --timing "
                   "decisions each, e.g. 4,8,12,16,18,20 (20 needs ~2 GB and ~12 s a decision).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def oracle(states: int, timing: int, steps: int, growth: str, as_json: bool) -> None:
    """Oracle time per decision, baselines against the oracle, environment steps per second."""
    for name, value in (("--states", states), ("--timing", timing), ("--steps", steps)):
        if value < 1:
            raise UserError(f"{name} must be at least 1, got {value}")
    from swarmctl.cli.train_set import parse_sizes

    sizes = list(parse_sizes(growth, "--growth", high=24)) if growth.strip() else []
    result: OracleBench = {
        "oracle_timing": oracle_timing(timing),
        "baselines": baselines_vs_oracle(states),
        "env": env_speed(steps),
        "states": states,
    }
    if sizes:
        result["oracle_growth"] = oracle_growth(sizes, timing)
    if as_json:
        click.echo(json.dumps(result, indent=1))
        return
    console = make_console()
    console.print(_timing_table(result["oracle_timing"]))
    if sizes:
        console.print(_growth_table(result["oracle_growth"]))
    console.print(_baseline_table(result["baselines"], states))
    e = result["env"]
    console.print(
        f"env: {e['steps_per_s']:.0f} steps/s at N = {e['n_uavs']} "
        f"({e['us_per_step']:.0f} µs per step wall, {e['cpu_us_per_step']:.0f} µs CPU)",
        highlight=False,
    )


def _timing_table(rows: list[TimingRow]) -> Table:
    table = Table(title="Oracle time per decision (table build + DP)")
    for col in ("model", "L", "N", "mean ms", "p95 ms", "max ms", "CPU mean ms"):
        table.add_column(col, justify="left" if col == "model" else "right")
    for r in rows:
        table.add_row(
            r["model"],
            str(r["blocks"]),
            str(r["n_uavs"]),
            f"{r['mean_ms']:.1f}",
            f"{r['p95_ms']:.1f}",
            f"{r['max_ms']:.1f}",
            f"{r['cpu_mean_ms']:.1f}",
        )
    return table


def _growth_table(rows: list[GrowthRow]) -> Table:
    table = Table(title="Exact DP against N (YOLOv5s-640, table build + DP)")
    for col in ("N", "L", "decisions", "median ms", "max ms", "value table MB"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(str(r["n_uavs"]), str(r["blocks"]), str(r["decisions"]),
                      f"{r['median_ms']:.1f}", f"{r['max_ms']:.1f}", f"{r['table_mb']:.1f}")
    return table


def _baseline_table(rows: list[BaselineRow], states: int) -> Table:
    table = Table(title=f"Baselines on {states} seeded states (N = 9, YOLOv5s-640)")
    for col in (
        "policy",
        "mean U",
        "gap to oracle",
        "completed",
        "AoI ms (completed)",
        "decide ms",
    ):
        table.add_column(col, justify="left" if col == "policy" else "right")
    for r in rows:
        aoi = "-" if r["aoi_ms_completed"] is None else f"{r['aoi_ms_completed']:.1f}"
        table.add_row(
            r["policy"],
            f"{r['utility']:.3f}",
            f"{r['gap_to_oracle']:.3f}",
            f"{100 * r['completion']:.1f} %",
            aoi,
            f"{r['decide_ms']:.2f}",
        )
    return table


def register(app: click.Group, bench: click.Group) -> None:
    bench.add_command(oracle)
