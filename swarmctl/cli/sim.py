"""`swarmctl sim`: run simulated MAVLink vehicles (`swarmctl bench sim` is in swarmctl.bench)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Literal, NotRequired, TypedDict

import click
from rich.table import Table

from swarmctl.console import echo_json_line, make_console
from swarmctl.errors import UserError

if TYPE_CHECKING:
    from vehicles_sim.swarm import Swarm


class Home(TypedDict):
    lat: float
    lon: float
    alt_m: float


class ListeningVehicle(TypedDict):
    sysid: int
    listen: str
    sends_to: list[str]
    home: Home


class Ready(TypedDict):
    """`swarmctl sim --json`'s first line: the vehicles listen."""

    event: Literal["ready"]
    speedup: float
    vehicles: list[ListeningVehicle]


class FlownVehicle(TypedDict):
    sysid: int
    mode: str
    distance_m: float
    energy_j: float
    battery_pct: float
    failsafe: str | None
    dropped_unsigned: NotRequired[int]


class Stopped(TypedDict):
    """`swarmctl sim --json`'s last line: what each vehicle flew."""

    event: Literal["stopped"]
    signed: bool
    vehicles: list[FlownVehicle]


@click.command("sim")
@click.option("--vehicles", "-n", default=1, show_default=True, help="Number of vehicles N.")
@click.option("--speedup", default=1.0, show_default=True,
              help="Simulated seconds per wall second, 1..200.")
@click.option("--home", default=None, help="LAT,LON[,ALT] of vehicle 0's home (PX4 SITL's).")
@click.option("--spacing", default=5.0, show_default=True,
              help="Metres east between neighbouring homes.")
@click.option("--offboard-port", default=14540, show_default=True,
              help="Vehicle i also sends to this + i (MAVSDK's udpin port); 0 = off.")
@click.option("--gcs-port", default=14550, show_default=True,
              help="Every vehicle sends to this ground-station port; 0 = off.")
@click.option("--listen-port", default=14580, show_default=True,
              help="Vehicle i listens on this + i (MAVProxy --master=udpout:...).")
@click.option("--position-rate", default=5.0, show_default=True,
              help="GLOBAL_POSITION_INT rate, Hz (SET_MESSAGE_INTERVAL can change it).")
@click.option("--param", "params", multiple=True, metavar="NAME=VALUE",
              help="Vehicle parameter, repeatable (ArduCopter names, e.g. FS_GCS_ENABLE=1).")
@click.option("--signing-key", type=click.Path(path_type=Path), default=None,
              help="MAVLink 2 signing: a file with the 32-byte secret as 64 hex digits "
              "(chmod 600). The vehicles sign all they send and drop unsigned frames.")
@click.option("--params-dir", type=click.Path(path_type=Path, file_okay=False), default=None,
              help="Parameter storage: vehicle N loads DIR/vehicleN.parm at start and "
              "writes it on every change and on MAV_CMD_PREFLIGHT_STORAGE.")
@click.option("--json", "as_json", is_flag=True,
              help="Instead of the tables on stderr, one JSON object per line on stdout: "
              "the vehicles and their ports once they listen, what each flew once stopped.")
def sim(vehicles: int, speedup: float, home: str | None, spacing: float, offboard_port: int,
        gcs_port: int, listen_port: int, position_rate: float, params: tuple[str, ...],
        signing_key: Path | None, params_dir: Path | None, as_json: bool) -> None:
    """Run N simulated vehicles in this process until Ctrl-C or SIGTERM."""
    from vehicles_sim import runner
    from vehicles_sim.swarm import Swarm

    try:
        config = runner.swarm_config(
            vehicles=vehicles, speedup=speedup, home=home, spacing=spacing,
            offboard_port=offboard_port, gcs_port=gcs_port, listen_port=listen_port,
            position_rate_hz=position_rate, params=params, signing_key=signing_key,
            params_dir=params_dir)
        swarm = Swarm(config)
    except ValueError as exc:
        raise UserError(str(exc)) from None

    def ready() -> None:
        doc = _ready_doc(swarm, speedup)
        if as_json:
            echo_json_line(doc)
        else:
            make_console(stderr=True).print(_ready_table(doc))

    try:
        runner.run_until_signal(swarm, ready)
    except OSError as exc:
        raise UserError(f"cannot open a vehicle's UDP port (--listen-port {listen_port}): "
                        f"{exc.strerror or exc}") from None
    doc = _flown_doc(swarm, signed=signing_key is not None)
    if as_json:
        echo_json_line(doc)
    else:
        make_console(stderr=True).print(_flown_table(doc))


def _ready_doc(swarm: Swarm, speedup: float) -> Ready:
    """The vehicles as they listen: what a ground station needs to reach each one."""
    rows: list[ListeningVehicle] = []
    for vehicle in swarm.vehicles:
        host, port = vehicle.address or ("?", 0)
        frame = vehicle.model.frame
        rows.append({"sysid": vehicle.sysid, "listen": f"{host}:{port}",
                     "sends_to": [f"{h}:{p}" for h, p in vehicle.destinations],
                     "home": {"lat": round(frame.lat0, 8), "lon": round(frame.lon0, 8),
                              "alt_m": frame.alt0}})
    return {"event": "ready", "speedup": speedup, "vehicles": rows}


def _ready_table(doc: Ready) -> Table:
    table = Table(title=f"{len(doc['vehicles'])} simulated vehicles at {doc['speedup']:g}x "
                  "(Ctrl-C stops)")
    for column in ("sysid", "listens on", "sends to", "home lat", "home lon"):
        table.add_column(column)
    for v in doc["vehicles"]:
        table.add_row(str(v["sysid"]), v["listen"], " ".join(v["sends_to"]),
                      f"{v['home']['lat']:.7f}", f"{v['home']['lon']:.7f}")
    return table


def _flown_doc(swarm: Swarm, signed: bool) -> Stopped:
    """What each vehicle flew, read once the swarm stopped; with signing, the unsigned
    frames each one dropped."""
    rows: list[FlownVehicle] = []
    for r, vehicle in zip(swarm.reports(), swarm.vehicles, strict=True):
        row: FlownVehicle = {"sysid": r.sysid, "mode": r.mode, "distance_m": round(r.distance_m, 2),
               "energy_j": round(r.energy_j, 1), "battery_pct": round(r.battery_pct, 2),
               "failsafe": r.failsafe}
        if signed:
            row["dropped_unsigned"] = vehicle.signing.dropped if vehicle.signing else 0
        rows.append(row)
    return {"event": "stopped", "signed": signed, "vehicles": rows}


def _flown_table(doc: Stopped) -> Table:
    table = Table(title="flown")
    signed = doc["signed"]
    for column in ("sysid", "mode", "distance m", "energy kJ", "battery %", "failsafe",
                   *(("dropped unsigned",) if signed else ())):
        table.add_column(column)
    for v in doc["vehicles"]:
        table.add_row(str(v["sysid"]), v["mode"], f"{v['distance_m']:.0f}",
                      f"{v['energy_j'] / 1e3:.1f}", f"{v['battery_pct']:.1f}",
                      v["failsafe"] or "-", *((str(v["dropped_unsigned"]),) if signed else ()))
    return table


def register(app: click.Group, bench: click.Group) -> None:
    app.add_command(sim)
