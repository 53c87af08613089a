"""`swarmctl router`: a zenoh router from the Python wheel, for multi-machine runs."""

from __future__ import annotations

import signal
import threading
from pathlib import Path

import click
from rich.console import Console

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
    try:
        session = zenoh.open(config)
    except zenoh.ZError as exc:
        raise UserError(f"cannot start a zenoh router on {listen}: {exc}") from None
    stop = threading.Event()
    # Both handled explicitly: a process started in the background by a non-interactive
    # shell inherits SIGINT ignored, and Python then installs no KeyboardInterrupt for it.
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    console = Console()
    console.print(f"zenoh router {session.zid()} listening on {listen} (Ctrl-C stops it)",
                  highlight=False)
    try:
        while not stop.wait(0.5):
            pass
    finally:
        session.close()
    console.print("router stopped")


def register(app: click.Group, bench: click.Group) -> None:
    app.add_command(router)
