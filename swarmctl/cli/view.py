"""`swarmctl view DIR`: replay a finished run in the browser view, or follow a flying one."""

from __future__ import annotations

import asyncio
import contextlib
from pathlib import Path

import click

from swarmctl.cli.run import STOP_SIGNALS


async def _serve(directory: Path, listen: str, rate: float, attach: bool) -> None:
    """Serve the replay (or, with `attach`, the flying run's live.json) until Ctrl-C or
    SIGTERM; the page keeps the run's end once it is reached. The loop's own handlers catch
    both, so a view started with SIGINT ignored (a non-interactive shell's background job)
    still stops on Ctrl-C."""
    from swarmctl.view.live_file import LIVE_FILE, LiveFileSource
    from swarmctl.view.replay import Replay, read_run
    from swarmctl.view.server import Source, ViewServer, parse_address

    host, port = parse_address(listen, "--listen")
    source: Source = (LiveFileSource(directory / LIVE_FILE) if attach
                      else Replay(read_run(directory), rate))
    server = await ViewServer(source, host, port, option="--listen").start()
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in STOP_SIGNALS:
        loop.add_signal_handler(sig, stop.set)
    doing = f"following {directory / LIVE_FILE}" if attach else f"replaying {directory}"
    click.echo(f"view: {server.url} ({doing}; Ctrl-C to stop)")
    try:
        await stop.wait()
    finally:
        for sig in STOP_SIGNALS:
            loop.remove_signal_handler(sig)
        await server.close()


@click.command("view")
@click.argument("directory", type=click.Path(path_type=Path, file_okay=False, exists=True))
@click.option("--listen", default="8080", show_default=True, metavar="[HOST:]PORT",
              help="Where the view listens (127.0.0.1 unless HOST is named; read-only).")
@click.option("--rate", type=click.FloatRange(0.1, 100.0), default=1.0, show_default=True,
              help="Replay speed, times the run's own wall pace.")
@click.option("--attach", is_flag=True,
              help="Follow the run flying into DIRECTORY now (its live.json), not a replay.")
def view_cmd(directory: Path, listen: str, rate: float, attach: bool) -> None:
    """Replay the run that `swarmctl run --out DIRECTORY` wrote (report.json, plan.json,
    mission.plan, flight.tlog) in the browser view, or with --attach follow the one flying
    there: docs/view.md."""
    with contextlib.suppress(KeyboardInterrupt):
        asyncio.run(_serve(directory, listen, rate, attach))


def register(app: click.Group, bench: click.Group) -> None:
    app.add_command(view_cmd)
