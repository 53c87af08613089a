"""`swarmctl bench planner`: every method against LKH-3 on the paper's random instances
(the rows are `planner_gaps`)."""

from __future__ import annotations

import click
from rich.table import Table

from swarmctl.console import echo_json, make_console
from swarmctl.errors import UserError

PAPER_SIZES = (10, 20, 30, 40, 50)
LARGE = {200: (5, 3.0, 10), 1000: (3, 10.0, 3)}
"""Large W: (instances, `best`/OR-Tools budget in s, LKH-3 runs); fewer, so the bench ends
(one LKH-3 run takes about a minute at W = 1000)."""


@click.command("planner")
@click.option("--instances", type=click.IntRange(1), default=20, show_default=True,
              help="Random instances per W in 10..50 (W = 200 and 1000 use fewer).")
@click.option("--sizes", default=None, help="Comma-separated W values (default 10..50,200,1000).")
@click.option("--reference-s", type=click.FloatRange(0.01), default=1.0, show_default=True,
              help="Budget of method best and of OR-Tools per instance for W <= 50.")
@click.option("--lkh-runs", type=click.IntRange(1), default=10, show_default=True,
              help="LKH-3 runs per instance (best kept) for W <= 50.")
@click.option("--seed0", type=click.IntRange(0), default=0, show_default=True,
              help="Seed of the first instance; the others follow it.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of the table.")
def bench_planner(instances: int, sizes: str | None, reference_s: float, lkh_runs: int,
                  seed0: int, as_json: bool) -> None:
    """Greedy, Algorithm 1, the default, best and OR-Tools against LKH-3, per W: mean and worst."""
    from dataclasses import asdict

    from swarmctl.bench.planner_gaps import METHODS, PAPER_REDUCTION_PCT, YARDSTICK, bench_row

    try:
        ws = [int(x) for x in sizes.split(",")] if sizes else [*PAPER_SIZES, *LARGE]
    except ValueError:
        raise UserError(f"--sizes: expected comma-separated integers, got {sizes!r}") from None
    if any(w < 2 for w in ws):
        raise UserError("--sizes: every W must be at least 2")
    rows = []
    with make_console(stderr=True).status("benchmarking") as status:
        for w in ws:
            n, limit, runs = LARGE.get(w, (instances, reference_s, lkh_runs))
            status.update(f"W = {w}: {n} instances")
            try:
                rows.append(bench_row(w, n, limit, runs, seed0))
            except ImportError as exc:
                raise UserError(str(exc)) from None
    if as_json:
        echo_json([asdict(r) for r in rows])
        return
    table = Table(title="swarmctl bench planner: F against LKH-3 (best of `runs`) on the paper's"
                  " instances; s: budget of best and reference; ms, CPU ms and / LKH per plan",
                  caption="12 km square, L in [0, 80] GB, theta = rho = 0.5, nu = 20 m/s,"
                  " 10 GB/min")
    for col in ("W", "n", "s", "runs", "method", "mean F", "vs greedy %", "paper %",
                "> LKH %", "worst % (seed)", "km > LKH %", "ms", "CPU ms", "/ LKH"):
        table.add_column(col, justify="left" if col == "method" else "right")
    names = (*METHODS, YARDSTICK)
    for r in rows:
        for m in names:
            first = m == names[0]
            table.add_row(
                str(r.targets) if first else "", str(r.instances) if first else "",
                f"{r.reference_s:g}" if first else "", str(r.lkh_runs) if first else "", m,
                f"{r.cost[m]:,.0f}", f"{r.reduction_pct[m]:.1f}",
                f"{PAPER_REDUCTION_PCT[r.targets]:.1f}" if first and
                r.targets in PAPER_REDUCTION_PCT else "",
                f"{r.gap_cost_pct[m]:.2f}",
                f"{r.worst_gap_cost_pct[m]:.2f} ({r.worst_seed[m]})" if m != YARDSTICK else "",
                f"{r.gap_distance_pct[m]:.2f}", f"{r.ms_per_plan[m]:.1f}",
                f"{r.cpu_ms_per_plan[m]:.1f}", f"{r.time_vs_lkh[m]:.3f}",
                end_section=m == names[-1])
    make_console().print(table)


def register(app: click.Group, bench: click.Group) -> None:
    bench.add_command(bench_planner)
