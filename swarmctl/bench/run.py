"""`swarmctl bench run`: the paper's W = 50 mission flown at several speed-ups."""

from __future__ import annotations

import asyncio
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, NotRequired, TypedDict

import click
from rich.table import Table

from swarmctl.console import make_console
from swarmctl.errors import UserError

if TYPE_CHECKING:
    from swarmctl.flight.report import Report

BENCH_MISSION = Path("missions/paper-w50.yaml")
BENCH_SPEEDUPS = (50.0, 100.0, 200.0)
BENCH_BATTERY_WH = 2000.0
"""The W = 50 tour needs about 570 Wh; the vehicles' 100 Wh default would end it early."""
FAITHFUL_PCT = 2.0


class BenchRow(TypedDict):
    """One speed-up of `swarmctl bench run` (a row of its table and its JSON)."""

    speedup: float | None
    completed: int
    vehicles: int
    wall_s: float
    sim_s: float | None
    upload_s: float
    planned_km: float
    flown_km: float
    flown_over_planned: float | None
    sim_vs_slowest_pct: NotRequired[float | None]
    faithful: NotRequired[bool]


def _bench_row(report: Report, wall_s: float) -> BenchRow:
    vehicles = report["vehicles"].values()
    return {
        "speedup": report["speedup"],
        "completed": sum(v["status"] == "completed" for v in vehicles),
        "vehicles": len(report["vehicles"]),
        "wall_s": round(wall_s, 2),
        "sim_s": report["duration_s"],
        "upload_s": report["upload_s"],
        "planned_km": report["planned_distance_m"] / 1000,
        "flown_km": report["flown_distance_m"] / 1000,
        "flown_over_planned": report["flown_over_planned"],
    }


@click.command("run")
@click.option("--mission", "mission_file", type=click.Path(path_type=Path),
              default=BENCH_MISSION, show_default=True)
@click.option("--speedups", default=",".join(f"{s:g}" for s in BENCH_SPEEDUPS),
              show_default=True, help="Comma-separated speed-ups to fly the mission at.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of the table.")
def bench_run(mission_file: Path, speedups: str, as_json: bool) -> None:
    """Fly the paper's W = 50, N = 9 mission at several speed-ups; find the fastest faithful.

    Faithful: every vehicle completes, flown/planned ground distance within 2 % of 1, and
    simulated duration within 2 % of the slowest speed-up's.
    """
    from swarmctl.flight.report import build_report
    from swarmctl.flight.run import RunOptions, execute
    from swarmctl.mission.files import load_mission
    from swarmctl.planner.routes import plan

    try:
        factors = sorted(float(x) for x in speedups.split(","))
    except ValueError:
        raise UserError(f"--speedups: expected comma-separated numbers, got {speedups!r}") from None
    if not factors or any(not 1.0 <= f <= 200.0 for f in factors):
        raise UserError("--speedups: each must be within [1, 200]")
    mission = load_mission(mission_file)
    route = plan(mission)
    rows: list[BenchRow] = []
    with make_console(stderr=True).status("flying") as status:
        for factor in factors:
            status.update(f"{mission.name} at speed-up {factor:g}")
            t0 = time.perf_counter()
            record = asyncio.run(execute(mission, route, RunOptions(
                speedup=factor, battery_wh=BENCH_BATTERY_WH)))
            rows.append(_bench_row(build_report(record, factor), time.perf_counter() - t0))
    base_sim = rows[0]["sim_s"]
    for row in rows:
        row["sim_vs_slowest_pct"] = (100.0 * (row["sim_s"] / base_sim - 1.0)
                                     if row["sim_s"] and base_sim else None)
        row["faithful"] = bool(
            row["completed"] == row["vehicles"] and row["flown_over_planned"] is not None
            and abs(row["flown_over_planned"] - 1.0) * 100 <= FAITHFUL_PCT
            and row["sim_vs_slowest_pct"] is not None
            and abs(row["sim_vs_slowest_pct"]) <= FAITHFUL_PCT)
    faithful = [r["speedup"] for r in rows if r["faithful"] and r["speedup"] is not None]
    best = max(faithful) if faithful else None
    if as_json:
        click.echo(json.dumps({"mission": mission.name, "rows": rows,
                               "highest_faithful_speedup": best}, indent=2))
        return
    table = Table(title=f"swarmctl bench run: {mission.name}, {len(route.stops)} targets, "
                  f"{mission.swarm.vehicles} vehicles, MAVLink over UDP")
    for col in ("speed-up", "done", "wall s", "sim s", "sim vs 1st %", "upload s",
                "plan km", "flown km", "flown/plan", "faithful"):
        table.add_column(col, justify="right")
    table.caption = ("upload s: all vehicles, first upload to last verified read-back; faithful:"
                     " all done, flown/plan and sim s within 2 % of 1 and of the first row")
    for r in rows:
        table.add_row(f"{r['speedup']:g}", f"{r['completed']}/{r['vehicles']}",
                      f"{r['wall_s']:.1f}", f"{r['sim_s']:.1f}" if r["sim_s"] else "-",
                      f"{r['sim_vs_slowest_pct']:+.2f}" if r["sim_vs_slowest_pct"] is not None
                      else "-", f"{r['upload_s']:.3f}", f"{r['planned_km']:.3f}",
                      f"{r['flown_km']:.3f}", f"{r['flown_over_planned']:.4f}",
                      "yes" if r["faithful"] else "no")
    console = make_console()
    console.print(table)
    console.print(f"highest faithful speed-up: {best:g}" if best else "no speed-up was faithful",
                  highlight=False)


def register(app: click.Group, bench: click.Group) -> None:
    bench.add_command(bench_run)
