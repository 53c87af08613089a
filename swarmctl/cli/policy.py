"""`swarmctl policy push|status`: hot-swap a policy into a running swarm, list versions."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

import click
from rich.table import Table

from swarmctl.console import make_console
from swarmctl.errors import UserError

if TYPE_CHECKING:
    import zenoh

    from vehicles_sim.bus.policy_msg import PolicyAck

F = TypeVar("F", bound=Callable[..., object])

DEFAULT_BUS_FILE = Path("out/run/bus.json")


@dataclass(frozen=True)
class Where:
    run: str
    endpoint: str
    router: bool
    credentials: Path | None
    """The run's bus credentials file (None: an unauthenticated router run)."""
    vehicles: frozenset[int] | None = None
    """The run's vehicle ids from its bus.json (None: not known, given by --run/--connect)."""


def _where(bus_file: Path, run: str | None, connect: str | None,
           credentials: Path | None) -> Where:
    """Where the run's bus is, from the options, else from the run's bus.json."""
    if connect is not None and run is not None:
        return Where(run, connect, True, credentials)
    try:
        saved = json.loads(bus_file.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise UserError(f"{bus_file}: cannot read the run's bus file ({exc}); pass --run and "
                        "--connect, or --bus-file of a running `swarmctl run`") from None
    saved_credentials = saved.get("credentials")
    return Where(run or saved["run"], connect or saved["connect"],
                 connect is not None or bool(saved.get("router")),
                 credentials or (Path(saved_credentials) if saved_credentials else None),
                 frozenset(saved["vehicles"]) if "vehicles" in saved else None)


def _session(where: Where) -> zenoh.Session:
    """A client of the router, or a peer linked to the run's hub on loopback, presenting
    the run's credentials."""
    from vehicles_sim.bus.auth import BusCredentials
    from vehicles_sim.bus.config import client_config, free_tcp_endpoint, peer_config
    from vehicles_sim.bus.session import open_session

    try:
        auth = BusCredentials.load(where.credentials) if where.credentials else None
        config = (client_config(where.endpoint, auth=auth) if where.router
                  else peer_config(free_tcp_endpoint(), [where.endpoint], auth=auth))
    except ValueError as exc:
        raise UserError(str(exc)) from None
    return open_session(config)


_bus_options = [
    click.option("--run", default=None, help="The run's name on the bus (default: bus.json's)."),
    click.option("--connect", default=None, metavar="tcp/HOST:PORT",
                 help="A zenoh router (or the run's hub) to reach the vehicles through."),
    click.option("--bus-file", type=click.Path(path_type=Path), default=DEFAULT_BUS_FILE,
                 show_default=True, help="bus.json that `swarmctl run` wrote in its --out."),
    click.option("--bus-credentials", type=click.Path(path_type=Path), default=None,
                 help="The bus's user:password file (default: bus.json's)."),
    click.option("--json", "as_json", is_flag=True, help="Print JSON."),
]


def bus_options(fn: F) -> F:
    for option in reversed(_bus_options):
        fn = option(fn)
    return fn


def _print(acks: dict[int, PolicyAck], title: str, as_json: bool) -> None:
    if as_json:
        click.echo(json.dumps({str(v): {"running": a.running, "pushed": a.pushed,
                                        "reason": a.reason} for v, a in sorted(acks.items())}))
        return
    table = Table(title=title)
    for col in ("vehicle", "running version", "refused"):
        table.add_column(col, justify="right")
    for vehicle, ack in sorted(acks.items()):
        table.add_row(str(vehicle), str(ack.running), ack.reason or "")
    make_console().print(table)


@click.group("policy")
def policy() -> None:
    """Hot-swap the task-assignment policy of a running swarm over zenoh."""


@policy.command("push")
@click.argument("checkpoint", type=click.Path(path_type=Path))
@click.option("--key", "key_file", type=click.Path(path_type=Path), required=True,
              help="HMAC key file, the one the run was started with (--policy-key).")
@click.option("--version", type=click.IntRange(1), default=None,
              help="Version to push (default: one above the highest running).")
@click.option("--timeout", type=click.FloatRange(0.1, 600), default=10.0, show_default=True,
              help="Seconds to wait for every vehicle's ack.")
@bus_options
def push(checkpoint: Path, key_file: Path, version: int | None, timeout: float,
         run: str | None, connect: str | None, bus_file: Path, bus_credentials: Path | None,
         as_json: bool) -> None:
    """Sign CHECKPOINT (a policy directory) and swap it into every vehicle of the run."""
    from swarmctl.dnn.policy_push import Pusher, checkpoint_weights, discover
    from vehicles_sim.bus.policy_msg import PolicyHeader, load_key, sign

    try:
        key = load_key(key_file)
        weights, arch, obs, act = checkpoint_weights(checkpoint)
    except (ValueError, FileNotFoundError) as exc:
        raise UserError(str(exc)) from None
    where = _where(bus_file, run, connect, bus_credentials)
    run = where.run
    session = _session(where)
    try:
        expected = where.vehicles
        status = discover(session, run, len(expected) if expected else None)
        if not status:
            raise UserError(f"no vehicle of run {run!r} answered at {where.endpoint}")
        version = version or max(a.running for a in status.values()) + 1
        pusher = Pusher(session, run)
        acks, took = pusher.push(sign(PolicyHeader(version, arch, obs, act), weights, key),
                                 set(expected or status), timeout)
        pusher.close()
    finally:
        session.close()
    _print(acks, f"policy version {version} to run {run}: last ack after {took * 1000:.0f} ms",
           as_json)
    refused = {v: a.reason for v, a in acks.items() if a.reason}
    silent = sorted(set(expected or status) - set(acks))
    if refused or silent:
        parts = [f"vehicle {v} refused ({why})" for v, why in sorted(refused.items())]
        parts += [f"vehicle {v} did not ack" for v in silent]
        raise UserError(f"version {version}: " + "; ".join(parts))


@policy.command("status")
@bus_options
def status(run: str | None, connect: str | None, bus_file: Path, bus_credentials: Path | None,
           as_json: bool) -> None:
    """List the policy version every vehicle of the run is deciding with."""
    from swarmctl.dnn.policy_push import discover

    where = _where(bus_file, run, connect, bus_credentials)
    session = _session(where)
    try:
        acks = discover(session, where.run, len(where.vehicles) if where.vehicles else None)
    finally:
        session.close()
    if not acks:
        raise UserError(f"no vehicle of run {where.run!r} answered at {where.endpoint}")
    run = where.run
    _print(acks, f"policy versions of run {run}", as_json)


def register(app: click.Group, bench: click.Group) -> None:
    app.add_command(policy)
