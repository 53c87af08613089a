"""One whole vehicle of `swarmctl run --processes`, in a process forked by the fork server.

Its MAVLink autopilot endpoint plus, on the zenoh bus, its compute node, policy agent and
liveliness token (`vehicles_sim.compute.vehicle_compute`). What every vehicle of the fleet shares
(arguments, keys, the DNN model with its weights) is built once by `preload` in the fork
server (`vehicles_sim.fork_server`) and inherited copy-on-write; `serve` is what one forked
vehicle runs. Every port a vehicle binds is the OS's pick (its MAVLink UDP socket, its zenoh
listener), and it reports its MAVLink address once ready; it sends MAVLink nowhere until
told where on its control pipe, so the controller picks its own ports after every vehicle
has bound its own, and no vehicle can take them first.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING

from vehicles_sim.swarm import Swarm, SwarmConfig

if TYPE_CHECKING:  # torch loads with them: `preload` imports them before the first fork
    from policies.models import SplitModel
    from vehicles_sim.bus.auth import BusCredentials
    from vehicles_sim.compute.vehicle_compute import DnnSpec

STOP_SIGNALS = {signal.SIGTERM, signal.SIGINT}


def fleet_parser() -> argparse.ArgumentParser:
    """What every vehicle of one run shares: the fork server's command line."""
    p = argparse.ArgumentParser(prog="python -m vehicles_sim.fork_server",
                                description="the vehicle processes of one swarmctl run")
    p.add_argument("--vehicles", type=int, required=True, help="N, the swarm's size")
    p.add_argument("--run", required=True, help="the run's name on the bus")
    p.add_argument("--speedup", type=float, default=1.0)
    p.add_argument("--home", required=True, help="LAT,LON,ALT of vehicle 0's home")
    p.add_argument("--spacing", type=float, default=5.0, help="metres between homes")
    p.add_argument("--param", action="append", default=[], help="NAME=VALUE")
    p.add_argument("--connect", required=True,
                   help="the leader's peer endpoint, or with --router the router")
    p.add_argument("--router", action="store_true", help="be a client of the --connect router")
    p.add_argument("--model", default="yolov5s")
    p.add_argument("--input-size", type=int, default=320)
    p.add_argument("--policy-key", type=Path, default=None)
    p.add_argument("--bus-credentials", type=Path, default=None,
                   help="the run's zenoh user:password file (vehicles_sim.bus.auth)")
    p.add_argument("--signing-key", type=Path, default=None,
                   help="MAVLink 2 signing key file (vehicles_sim.signing)")
    return p


@dataclass(frozen=True)
class Preloaded:
    """Everything the fleet's vehicles share, built before the first fork."""

    args: argparse.Namespace
    spec: DnnSpec
    """The run's `DnnSpec`, its policy shapes already computed."""
    models: dict[str, SplitModel]
    """Model name -> `SplitModel`: one set of weights, shared by every forked vehicle."""
    home: tuple[float, float, float]
    params: dict[str, float]
    policy_key: bytes | None
    auth: BusCredentials | None
    signing_key: bytes | None


def preload(argv: list[str] | None = None) -> Preloaded:
    """Parse the fleet's arguments, import torch and build the model (no thread started)."""
    from vehicles_sim import runner
    from vehicles_sim.bus.auth import BusCredentials
    from vehicles_sim.bus.policy_msg import load_key
    from vehicles_sim.compute.vehicle_compute import DnnSpec
    from vehicles_sim.signing import load_signing_key

    args = fleet_parser().parse_args(argv)
    spec = DnnSpec(args.run, args.vehicles, args.model, args.input_size)
    _ = spec.shapes  # cached now, so no vehicle builds the swarm's environment again
    return Preloaded(
        args=args, spec=spec, models={args.model: spec.build_model()},
        home=runner.parse_home(args.home), params=runner.parse_params(args.param),
        policy_key=load_key(args.policy_key) if args.policy_key else None,
        auth=BusCredentials.load(args.bus_credentials) if args.bus_credentials else None,
        signing_key=load_signing_key(args.signing_key) if args.signing_key else None)


def parse_destinations(line: str) -> list[tuple[str, int]]:
    """'HOST:PORT HOST:PORT ...' -> where the vehicle sends its MAVLink."""
    from vehicles_sim.bus.nodes import parse_address

    return [parse_address(word, "destination") for word in line.split()]


def serve(pre: Preloaded, index: int, report: Callable[[str], None], control: IO[bytes]) -> None:
    """Run vehicle `index` until SIGTERM or SIGINT (blocked by the caller before any thread
    starts, so every thread inherits the mask and the signal waits for `sigwait`)."""
    from policies.env.assignment import LEADER
    from vehicles_sim.bus.config import any_port_endpoint, client_config, peer_config
    from vehicles_sim.bus.nodes import format_address
    from vehicles_sim.bus.session import open_session
    from vehicles_sim.compute.vehicle_compute import VehicleCompute

    a = pre.args
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, force=True,
                        format=f"vehicle {index}: %(levelname)s %(message)s")
    swarm = Swarm(SwarmConfig(
        vehicles=1, first_index=index, speedup=a.speedup, home=pre.home, spacing_m=a.spacing,
        offboard_base_port=None, gcs_port=None, listen_base_port=0, params=pre.params,
        signing_key=pre.signing_key))
    config = (client_config(a.connect, auth=pre.auth) if a.router
              else peer_config(any_port_endpoint(), [a.connect], auth=pre.auth))
    session = open_session(config)
    swarm.start()
    compute = VehicleCompute(session, pre.spec, index, pre.models, pre.policy_key,
                             policy_agent=index != LEADER)
    threading.Thread(target=_follow_control, args=(swarm, index, control), daemon=True,
                     name="control").start()
    report(f"ready {index} {format_address(*swarm.addresses[0])}")
    try:
        signal.sigwait(STOP_SIGNALS)
    finally:
        compute.close()
        session.close()
        swarm.stop()


def _follow_control(swarm: Swarm, index: int, control: IO[bytes]) -> None:
    """Each line from the fork server names every address the vehicle sends to from then
    on; the pipe closes when the server goes."""
    for line in control:
        try:
            swarm.set_destinations(index, parse_destinations(line.decode()))
        except (ValueError, TimeoutError) as exc:
            logging.getLogger(__name__).warning("bad destinations %r: %s", line, exc)
