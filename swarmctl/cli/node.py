"""`swarmctl node`: vehicles on this host, on a zenoh router, until SIGINT or SIGTERM."""

from __future__ import annotations

import logging
import signal
import time
from pathlib import Path
from typing import TYPE_CHECKING

import click

from swarmctl.console import make_console
from swarmctl.errors import UserError

if TYPE_CHECKING:
    from vehicles_sim.node_host import NodeConfig

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
STOP_POLL_S = 0.1


def _record_stop_signals() -> list[int]:
    """Handlers that only append the signal to the returned list, for the main thread to
    poll. Not a mask and sigwait, as `swarmctl router` does: by the time a command runs,
    numpy's BLAS pool threads exist without the mask, and a SIGTERM the kernel gave one of
    them (the main thread not yet in sigwait) killed the process (exit -15). Not an Event
    either: a handler can run while the main thread holds the Event's lock."""
    stopped: list[int] = []
    for sig in STOP_SIGNALS:
        signal.signal(sig, lambda signum, _frame: stopped.append(signum))
    return stopped


@click.command("node")
@click.option("--connect", required=True, metavar="tcp/HOST:PORT",
              help="The zenoh router (swarmctl router) the vehicles join.")
@click.option("--ids", required=True, metavar="IDS",
              help="Vehicle ids this process serves: a range or a comma list (0-3, 4,6,7). "
              "Vehicle i is MAVLink sysid i+1.")
@click.option("--mavlink-listen", default="127.0.0.1:14580", show_default=True,
              metavar="HOST:PORT", help="Vehicle i listens on HOST:PORT+i (UDP); PORT 0: the "
              "OS picks each port and the announcement names it.")
@click.option("--gcs", default="127.0.0.1:14550", show_default=True, metavar="HOST:PORT",
              help="A ground station every vehicle always sends to ('off': none). A "
              "controller that flies the vehicles tells them its own ports when it joins.")
@click.option("--speedup", type=click.FloatRange(1.0, 200.0), default=50.0, show_default=True,
              help="Simulated seconds per wall second: the run must fly at the same.")
@click.option("--home", default=None, metavar="LAT,LON[,ALT]",
              help="Vehicle 0's home (the mission's origin; vehicle i stands 5 m x i east). "
              "Default: PX4 SITL's, the demo's origin.")
@click.option("--battery-wh", type=click.FloatRange(0.01, 10000.0), default=None,
              help="Battery of every vehicle, Wh (default: the vehicles' 100 Wh).")
@click.option("--signing-key", type=click.Path(path_type=Path), default=None,
              help="MAVLink 2 signing key file (as swarmctl sim): the vehicles sign all they "
              "send and drop unsigned frames; the run needs the same key.")
@click.option("--credentials", type=click.Path(path_type=Path), default=None,
              help="The router's user:password file (swarmctl router --credentials).")
@click.option("--policy-key", type=click.Path(path_type=Path), default=None,
              help="HMAC key file that pushed policies must be signed with (as the run's).")
@click.option("--model", "models", multiple=True, default=("yolov5s@320",), show_default=True,
              metavar="NAME@SIZE", help="A DNN the vehicles hold, repeatable.")
@click.option("--threads", type=click.IntRange(1, 256), default=1, show_default=True,
              help="torch intra-op threads of this process: its vehicles' stages run side by "
              "side, and on a small host more threads made each forward slower (docs/bus.md).")
def node(connect: str, ids: str, mavlink_listen: str, gcs: str, speedup: float,
         home: str | None, battery_wh: float | None, signing_key: Path | None,
         credentials: Path | None, policy_key: Path | None, models: tuple[str, ...],
         threads: int) -> None:
    """Serve vehicles IDS (MAVLink endpoint + compute node each) on a zenoh router, announced
    for `swarmctl run --nodes` to fly, until Ctrl-C or SIGTERM."""
    stopped = _record_stop_signals()
    import torch
    import zenoh

    from vehicles_sim.node_host import NodeHost

    config = _config(connect, ids, mavlink_listen, gcs, speedup, home, battery_wh,
                     signing_key, credentials, policy_key, models)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
    torch.set_num_threads(threads)  # a process entry point: its settings are its own
    console = make_console()
    host = NodeHost(config)
    try:
        host.start()
    except (OSError, TimeoutError) as exc:
        raise UserError(f"cannot start the vehicles ({exc})") from None
    except zenoh.ZError as exc:  # the router is not there, or refused the credentials
        raise UserError(f"cannot join the router at {connect}: {exc}") from None
    try:
        for a in host.announcements():
            console.print(f"vehicle {a.vehicle}: sysid {a.sysid}, MAVLink {a.mavlink}, "
                          f"{', '.join(a.models)}", highlight=False, markup=False)
        console.print(f"ready: {len(config.ids)} vehicles on {connect} (Ctrl-C stops them)",
                      highlight=False, markup=False)
        while not stopped:
            time.sleep(STOP_POLL_S)
    finally:
        host.close()
    console.print("vehicles stopped", highlight=False)


def _config(connect: str, ids: str, listen: str, gcs: str, speedup: float, home: str | None,
            battery_wh: float | None, signing_key: Path | None, credentials: Path | None,
            policy_key: Path | None, models: tuple[str, ...]) -> NodeConfig:
    """The options as a `NodeConfig`; a UserError names the one that is wrong."""
    from vehicles_sim import runner
    from vehicles_sim.bus.auth import BusCredentials
    from vehicles_sim.bus.config import check_endpoint
    from vehicles_sim.bus.nodes import parse_address, parse_ids
    from vehicles_sim.bus.policy_msg import load_key
    from vehicles_sim.node_host import NodeConfig
    from vehicles_sim.params import battery_params
    from vehicles_sim.signing import load_signing_key
    from vehicles_sim.swarm import DEFAULT_HOME

    try:
        return NodeConfig(
            ids=parse_ids(ids), router=check_endpoint(connect),
            listen=parse_address(listen, "--mavlink-listen", allow_port_zero=True),
            gcs=None if gcs == "off" else parse_address(gcs, "--gcs"), speedup=speedup,
            home=runner.parse_home(home) if home else DEFAULT_HOME,
            params=battery_params(battery_wh) if battery_wh else {},
            signing_key=load_signing_key(signing_key) if signing_key else None,
            credentials=BusCredentials.load(credentials) if credentials else None,
            policy_key=load_key(policy_key) if policy_key else None,
            models=tuple(_model(m) for m in models))
    except (ValueError, OSError) as exc:
        raise UserError(str(exc)) from None


def _model(text: str) -> tuple[str, int]:
    """'yolov5s@320' -> ('yolov5s', 320): a model with a shipped profile, which the run's
    task stream and the policy's shapes are built from."""
    from policies.models import MODELS, check_input_size
    from policies.profile import load_profile

    name, sep, size = text.partition("@")
    if name not in MODELS or not sep or not size.isdigit():
        raise ValueError(f"--model wants NAME@SIZE with NAME one of {', '.join(MODELS)}; "
                         f"got {text!r}")
    try:
        load_profile(name, check_input_size(name, int(size)))
    except KeyError as exc:
        raise ValueError(f"--model {text}: {exc.args[0]}") from None
    return name, int(size)


def register(app: click.Group, bench: click.Group) -> None:
    app.add_command(node)
