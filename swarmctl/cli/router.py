"""`swarmctl router`: a zenoh router from the Python wheel, for multi-machine runs."""

from __future__ import annotations

import os
import signal
import sys
import threading

import click
from rich.console import Console

from swarmctl.errors import UserError


@click.command("router")
@click.option("--listen", default="tcp/127.0.0.1:7447", show_default=True,
              help="Endpoint to accept vehicles and controllers on (tcp/HOST:PORT).")
def router(listen: str) -> None:
    """Run a zenoh router until Ctrl-C; point runs at it with --connect."""
    import zenoh

    from vehicles_sim.bus.config import router_config, to_zenoh

    try:
        config = to_zenoh(router_config(listen))
    except ValueError as exc:
        raise UserError(f"--listen: {exc}") from None
    try:
        session = zenoh.open(config)
    except zenoh.ZError as exc:
        raise UserError(f"cannot start a zenoh router on {listen}: {exc}") from None
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    console = Console()
    console.print(f"zenoh router {session.zid()} listening on {listen} (Ctrl-C stops it)",
                  highlight=False)
    try:
        while not stop.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        closed = _close_within(session, CLOSE_TIMEOUT_S)
    console.print("router stopped" if closed else
                  f"router stopped (its zenoh session had not closed after {CLOSE_TIMEOUT_S:g} s)")
    if not closed:
        sys.stdout.flush()
        os._exit(0)  # the session's threads would keep the process alive; the OS frees its sockets


CLOSE_TIMEOUT_S = 5.0
"""How long Ctrl-C waits for the zenoh session to close before the process exits anyway
(seen once in a CI run: a router still not gone 10 s after SIGINT)."""


def _close_within(session: object, timeout_s: float) -> bool:
    """Close `session` on a helper thread; False if it had not finished within `timeout_s`."""
    closer = threading.Thread(target=session.close, daemon=True)  # type: ignore[attr-defined]
    closer.start()
    closer.join(timeout_s)
    return not closer.is_alive()


def register(app: click.Group, bench: click.Group) -> None:
    app.add_command(router)
