"""`swarmctl plan` and `swarmctl missions generate`."""

from __future__ import annotations

import time
from pathlib import Path

import click
from rich.markup import escape
from rich.table import Table

from swarmctl.console import echo_json, make_console
from swarmctl.errors import UserError
from swarmctl.mission.route import Route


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


def register(app: click.Group, bench: click.Group) -> None:
    app.add_command(plan_cmd)
    app.add_command(missions)
