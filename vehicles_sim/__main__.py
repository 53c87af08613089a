"""`python -m vehicles_sim`: one simulated vehicle (or a few) in this OS process.

The multi-process runs start one of these per vehicle with `--index i`: sysid i+1, sending
to 14540+i and 14550, listening on 14580+i, homed i*spacing metres east of --home.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from vehicles_sim import runner
from vehicles_sim.clock import MAX_SPEEDUP, MIN_SPEEDUP
from vehicles_sim.swarm import (
    GCS_PORT,
    LISTEN_BASE_PORT,
    OFFBOARD_BASE_PORT,
    Swarm,
)


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--index", default=0, show_default=True, help="Vehicle index i (sysid i+1).")
@click.option("--vehicles", default=1, show_default=True, help="Vehicles from --index on.")
@click.option("--speedup", default=1.0, show_default=True,
              type=click.FloatRange(MIN_SPEEDUP, MAX_SPEEDUP), help="Simulated/wall time.")
@click.option("--home", default=None, help="LAT,LON[,ALT] of vehicle 0's home.")
@click.option("--spacing", default=5.0, show_default=True, help="Metres between homes.")
@click.option("--offboard-port", default=OFFBOARD_BASE_PORT, show_default=True,
              help="Base of the per-vehicle ports sent to (14540+i); 0 = off.")
@click.option("--gcs-port", default=GCS_PORT, show_default=True,
              help="Ground-station port every vehicle sends to; 0 = off.")
@click.option("--listen-port", default=LISTEN_BASE_PORT, show_default=True,
              help="Base of the ports the vehicles listen on (14580+i).")
@click.option("--position-rate", default=5.0, show_default=True,
              help="GLOBAL_POSITION_INT rate, Hz.")
@click.option("--param", "params", multiple=True, help="NAME=VALUE, repeatable.")
@click.option("--params-dir", type=click.Path(path_type=Path, file_okay=False), default=None,
              help="Load and store parameters in DIR/vehicleN.parm.")
def main(index: int, vehicles: int, speedup: float, home: str | None, spacing: float,
         offboard_port: int, gcs_port: int, listen_port: int, position_rate: float,
         params: tuple[str, ...], params_dir: Path | None) -> None:
    """Run simulated MAVLink vehicles until Ctrl-C or SIGTERM."""
    try:
        config = runner.swarm_config(
            vehicles=vehicles, first_index=index, speedup=speedup, home=home, spacing=spacing,
            offboard_port=offboard_port, gcs_port=gcs_port, listen_port=listen_port,
            position_rate_hz=position_rate, params=params, params_dir=params_dir)
        swarm = Swarm(config)
    except ValueError as exc:
        raise click.UsageError(str(exc)) from None

    def ready() -> None:
        for vehicle in swarm.vehicles:
            host, port = vehicle.address or ("?", 0)
            click.echo(f"vehicle sysid {vehicle.sysid} listening on {host}:{port}, sending to "
                       + ", ".join(f"{h}:{p}" for h, p in vehicle.destinations), err=True)

    try:
        runner.run_until_signal(swarm, ready)
    except OSError as exc:
        raise click.ClickException(f"cannot open a vehicle's UDP port: {exc}") from None


if __name__ == "__main__":
    sys.exit(main())
