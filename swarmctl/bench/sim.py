"""`swarmctl bench sim`: the simulated vehicles' real-time capacity and MAVSDK upload times
(the measurements are `sim_capacity`)."""

from __future__ import annotations

import click
from rich.table import Table

from swarmctl.console import echo_json, make_console
from swarmctl.errors import UserError


@click.command("sim")
@click.option("--vehicles", "-n", default=100, show_default=True,
              help="Vehicles in the 1x load run.")
@click.option("--seconds", default=5.0, show_default=True, help="Length of each load run.")
@click.option("--rate", default=10.0, show_default=True, help="Position telemetry rate, Hz.")
@click.option("--mavsdk-vehicles", default=10, show_default=True,
              help="Vehicles uploaded to at once through MAVSDK.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
def bench_sim(vehicles: int, seconds: float, rate: float, mavsdk_vehicles: int,
              as_json: bool) -> None:
    """N vehicles at 1x with position telemetry, uploads meanwhile; MAVSDK upload times."""
    import asyncio
    import statistics

    from swarmctl.bench import sim_capacity
    from vehicles_sim.swarm import MAX_SYSID

    if not 1 <= vehicles <= MAX_SYSID or not 1 <= mavsdk_vehicles <= MAX_SYSID:
        raise UserError(f"--vehicles and --mavsdk-vehicles must be in 1..{MAX_SYSID}")
    if seconds <= 0 or not 0 < rate <= 50:
        raise UserError("--seconds must be positive and --rate in (0, 50] Hz")
    console = make_console(stderr=True)
    with console.status(f"{vehicles} vehicles at 1x for {seconds:g} s ..."):
        load = sim_capacity.run_load(vehicles, seconds, rate)
    with console.status("largest N that keeps real time ..."):
        largest, sweep = sim_capacity.largest_real_time(vehicles, MAX_SYSID, seconds, rate)
    with console.status(f"MAVSDK uploads to {mavsdk_vehicles} vehicles ..."):
        uploads = asyncio.run(sim_capacity.mavsdk_uploads(mavsdk_vehicles))
    result = {
        "vehicles": load.vehicles, "rate_hz": rate, "seconds": round(load.seconds, 2),
        "cpu_per_vehicle_pct": round(load.cpu_per_vehicle_pct, 3),
        "cpu_total_pct": round(100 * load.cpu_s / load.seconds, 1),
        "worst_position_delivery": round(load.worst_delivery, 3),
        "uploads_answered": load.uploads_ok,
        "upload_median_ms_under_load": round(load.upload_median_s * 1e3, 1),
        "real_time": load.real_time,
        "largest_real_time_n": largest,
        "largest_n_capped_by_sysids": largest == MAX_SYSID,
        "sweep": [{"vehicles": r.vehicles, "worst_position_delivery": round(r.worst_delivery, 3),
                   "cpu_per_vehicle_pct": round(r.cpu_per_vehicle_pct, 3),
                   "real_time": r.real_time} for r in sweep],
        "mavsdk_vehicles": mavsdk_vehicles,
        "mavsdk_upload_50_median_ms": round(statistics.median(uploads) * 1e3, 1),
        "mavsdk_upload_50_max_ms": round(max(uploads) * 1e3, 1),
    }
    if as_json:
        echo_json(result)
        return
    table = Table(title="bench sim (1x, one process, one asyncio loop)")
    table.add_column("measure")
    table.add_column("value", justify="right")
    rows = [
        (f"vehicles ({rate:g} Hz positions, {load.seconds:.1f} s)", str(load.vehicles)),
        ("CPU per vehicle, % of a core", f"{load.cpu_per_vehicle_pct:.3f}"),
        ("CPU all vehicles, % of a core", f"{result['cpu_total_pct']}"),
        ("worst position delivery", f"{load.worst_delivery:.1%}"),
        ("50-item uploads answered", f"{load.uploads_ok}/{load.vehicles}"),
        ("median upload under load, ms", f"{result['upload_median_ms_under_load']}"),
        ("keeps real time", "yes" if load.real_time else "no"),
        ("largest real-time N", f"{largest}" + (" (sysid limit)"
                                                          if largest == MAX_SYSID else "")),
        ("sweep N:worst delivery", " ".join(f"{r.vehicles}:{r.worst_delivery:.0%}"
                                            for r in sweep)),
        (f"MAVSDK 50 items x{mavsdk_vehicles}, median ms",
         f"{result['mavsdk_upload_50_median_ms']}"),
        (f"MAVSDK 50 items x{mavsdk_vehicles}, max ms", f"{result['mavsdk_upload_50_max_ms']}"),
    ]
    for row in rows:
        table.add_row(*row)
    make_console().print(table)


def register(app: click.Group, bench: click.Group) -> None:
    bench.add_command(bench_sim)
