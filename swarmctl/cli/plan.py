"""`swarmctl plan`, `swarmctl missions generate` and `swarmctl bench planner`."""

from __future__ import annotations

import time
from pathlib import Path

import click
from rich.markup import escape
from rich.table import Table

from swarmctl.cli.console import echo_json, make_console
from swarmctl.errors import UserError
from swarmctl.mission.route import Route

PAPER_SIZES = (10, 20, 30, 40, 50)
LARGE = {200: (5, 3.0, 10), 1000: (3, 10.0, 3)}
"""Large W: (instances, `best`/OR-Tools budget in s, LKH-3 runs); fewer, so the bench ends
(one LKH-3 run takes about a minute at W = 1000)."""


@click.command("plan")
@click.argument("file", type=click.Path(path_type=Path))
@click.option("--out", "out", type=click.Path(path_type=Path), default=Path("out"),
              show_default=True, help="Directory for the four output files.")
@click.option("--method", type=click.Choice(["randomized-greedy", "greedy", "reference", "best"]),
              default=None, help="Override the mission's planner.method.")
@click.option("--json", "as_json", is_flag=True,
              help="Print plan.json and the files written as one JSON object instead of the "
              "table (warnings go to stderr).")
def plan_cmd(file: Path, out: Path, method: str | None, as_json: bool) -> None:
    """Plan the route of mission FILE and write it for QGroundControl and MAVProxy."""
    from swarmctl.mission.files import load_mission
    from swarmctl.mission.flight_energy import flight_energy
    from swarmctl.mission.plan_outputs import gain_pct, plan_json, write_plan_outputs
    from swarmctl.planner.routes import plan

    mission = load_mission(file)
    t0 = time.perf_counter()
    route = plan(mission, method)
    planner_s = time.perf_counter() - t0
    greedy = plan(mission, "greedy")
    energy = flight_energy(route, mission)
    try:
        paths = write_plan_outputs(out, mission, route, greedy, planner_s, energy)
    except OSError as exc:
        raise UserError(f"{out}: cannot write the plan ({exc.strerror or exc})") from None
    console = make_console(stderr=as_json)
    if as_json:
        echo_json({**plan_json(route, greedy, planner_s, energy),
                   "files": [str(p) for p in paths]})
    else:
        console.print(visit_table(route))
        console.print(
            f"order: {' '.join(route.sequence)}\n"
            f"F = {route.cost:,.1f}   distance = {route.distance_m / 1000:.3f} km   "
            f"({planner_s * 1000:.1f} ms)\n"
            f"greedy: F = {greedy.cost:,.1f}   distance = {greedy.distance_m / 1000:.3f} km   "
            f"gain over greedy: {gain_pct(route, greedy):.1f} % in F", highlight=False,
            markup=False)
        console.print("wrote " + ", ".join(str(p) for p in paths), highlight=False, markup=False)
    if (warning := energy.warning()) is not None:
        console.print("[yellow]warning[/]: " + escape(warning), highlight=False)


def visit_table(route: Route) -> Table:
    """One row per target in visit order: the leg that reaches it, then what it asks there
    (its task, the time to process it, the hover that waits for that); a last row for the
    way home. A leg's `t_q_s` belongs to the target it leaves, so it is read from the next
    leg."""
    table = Table(title=escape(f"{route.mission}: {route.method}, seed {route.seed}"),
                  caption="distance, t_next: the leg from the previous stop (Eq. 8); "
                  "t_q: time to process the target's data (Eq. 24); hover: the wait there "
                  "so that it is processed when the next stop is reached")
    for col in ("#", "target", "from", "distance m", "t_next s", "task GB", "t_q s", "hover s"):
        table.add_column(col, justify="left" if col in ("target", "from") else "right")
    for i, (stop, arrive, leave) in enumerate(
            zip(route.stops, route.legs, route.legs[1:], strict=False), start=1):
        table.add_row(str(i), escape(stop.id), escape(arrive.from_id),
                      f"{arrive.distance_m:,.0f}", f"{arrive.t_next_s:.1f}",
                      f"{stop.task_gb:.1f}", f"{leave.t_q_s:.1f}", f"{stop.hover_s:.1f}")
    home = route.legs[-1]
    table.add_row("", escape(home.to_id), escape(home.from_id), f"{home.distance_m:,.0f}",
                  f"{home.t_next_s:.1f}", "", "", "")
    return table


@click.group("missions")
def missions() -> None:
    """Mission files: generate the paper's scenarios."""


@missions.command("generate")
@click.option("--targets", "-w", type=click.IntRange(1, 5000), required=True, help="W.")
@click.option("--seed", type=click.IntRange(0), default=1, show_default=True)
@click.option("--vehicles", type=click.IntRange(1, 250), default=9, show_default=True)
@click.option("--name", default=None, help="Mission name (default paper-wW).")
@click.option("--out", type=click.Path(path_type=Path), required=True)
def generate(targets: int, seed: int, vehicles: int, name: str | None, out: Path) -> None:
    """Write the paper's scenario: W targets in 12 km x 12 km, tasks uniform in [0, 80] GB."""
    from swarmctl.mission.files import Mission, parse_mission, to_yaml
    from swarmctl.planner.instances import paper_instance
    from vehicles_sim.swarm import DEFAULT_HOME

    inst = paper_instance(targets, seed)
    mission = Mission.model_validate({
        "name": name or f"paper-w{targets}",
        "origin": dict(zip(("lat", "lon", "alt_m"), DEFAULT_HOME, strict=True)),
        "altitude_m": 120.0,
        "speed_mps": 20.0,
        "swarm": {"vehicles": vehicles, "formation": "v", "spacing_m": 30.0},
        "planner": {"method": "randomized-greedy", "k": 5, "theta": 0.5, "rho": 0.5,
                    "processing_rate_gb_per_min": 10.0, "restarts": 64, "seed": 1},
        "targets": [
            {"id": f"T{q + 1}", "east_m": float(e), "north_m": float(n), "task_gb": float(L)}
            for q, ((e, n), L) in enumerate(zip(inst.east_north_m, inst.task_gb, strict=True))
        ],
    })
    text = to_yaml(mission, comment=(
        f"The paper's scenario (Section 7, Table II): {targets} targets uniform in 12 km x 12 km "
        f"around home,\ntasks uniform in [0, 80] GB. Generated by:\n  swarmctl missions generate "
        f"--targets {targets} --seed {seed} --out {out}"))
    parse_mission(text, str(out))
    try:
        out.write_text(text)
    except OSError as exc:
        raise UserError(f"{out}: cannot write ({exc.strerror or exc})") from None
    make_console().print(f"wrote {out}: {targets} targets, seed {seed}", highlight=False)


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

    from swarmctl.planner.bench import METHODS, PAPER_REDUCTION_PCT, YARDSTICK, bench_row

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
    app.add_command(plan_cmd)
    app.add_command(missions)
    bench.add_command(bench_planner)
