"""`swarmctl router`: a zenoh router from the Python wheel, for multi-machine runs."""

from __future__ import annotations

import signal
from pathlib import Path

import click

from swarmctl.console import make_console
from swarmctl.errors import UserError


@click.command("router")
@click.option("--listen", default="tcp/127.0.0.1:7447", show_default=True,
              help="Endpoint to accept vehicles and controllers on (tcp/HOST:PORT).")
@click.option("--credentials", type=click.Path(path_type=Path), default=None,
              help="A private user:password file: only sessions that present the pair "
              "(swarmctl run --bus-credentials) are let in. Without it, anyone who can "
              "reach the endpoint is.")
def router(listen: str, credentials: Path | None) -> None:
    """Run a zenoh router until Ctrl-C; point runs at it with --connect."""
    import zenoh

    from vehicles_sim.bus.auth import BusCredentials
    from vehicles_sim.bus.config import router_config, to_zenoh

    try:
        auth = BusCredentials.load(credentials) if credentials else None
    except ValueError as exc:
        raise UserError(f"--credentials: {exc}") from None
    try:
        config = to_zenoh(router_config(listen, auth=auth))
    except ValueError as exc:
        raise UserError(f"--listen: {exc}") from None
    # Taken by sigwait, not by handlers (a handler setting an Event the main thread waits
    # on can deadlock on the Event's lock), and blocked before zenoh starts its threads so
    # they inherit the mask. A blocked signal is never discarded, so this also holds for a
    # process a non-interactive shell started with SIGINT ignored.
    stop_signals = {signal.SIGINT, signal.SIGTERM}
    signal.pthread_sigmask(signal.SIG_BLOCK, stop_signals)
    try:
        session = zenoh.open(config)
    except zenoh.ZError as exc:
        raise UserError(f"cannot start a zenoh router on {listen}: {exc}") from None
    console = make_console()
    console.print(f"zenoh router {session.zid()} listening on {listen} (Ctrl-C stops it)",
                  highlight=False)
    try:
        signal.sigwait(stop_signals)
    finally:
        session.close()
    console.print("router stopped")


def register(app: click.Group, bench: click.Group) -> None:
    app.add_command(router)
