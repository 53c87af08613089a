"""`python -m vehicles_sim.node`: one whole vehicle in its own OS process.

Its MAVLink autopilot endpoint (as `python -m vehicles_sim --index i`) plus, on the zenoh
bus, its compute node, policy agent and liveliness token (`vehicles_sim.compute.vehicle`).
Prints `ready` on stdout once both are up; runs until SIGTERM or SIGINT. `swarmctl run
--processes` starts one per vehicle.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
from pathlib import Path

from vehicles_sim.swarm import Swarm, SwarmConfig

STOP_SIGNALS = {signal.SIGTERM, signal.SIGINT}


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--index", type=int, required=True, help="vehicle index i (sysid i+1)")
    p.add_argument("--vehicles", type=int, required=True, help="N, the swarm's size")
    p.add_argument("--run", required=True, help="the run's name on the bus")
    p.add_argument("--speedup", type=float, default=1.0)
    p.add_argument("--home", required=True, help="LAT,LON,ALT of vehicle 0's home")
    p.add_argument("--spacing", type=float, default=5.0, help="metres between homes")
    p.add_argument("--offboard-port", type=int, required=True, help="base port: i sends to +i")
    p.add_argument("--gcs-port", type=int, required=True)
    p.add_argument("--param", action="append", default=[], help="NAME=VALUE")
    p.add_argument("--listen", help="peer mode: this vehicle's tcp/127.0.0.1:PORT")
    p.add_argument("--connect", action="append", default=[],
                   help="peer endpoints to link to, or with --router the router")
    p.add_argument("--router", action="store_true", help="be a client of the --connect router")
    p.add_argument("--model", default="yolov5s")
    p.add_argument("--input-size", type=int, default=320)
    p.add_argument("--policy-key", type=Path, default=None)
    p.add_argument("--bus-credentials", type=Path, default=None,
                   help="the run's zenoh user:password file (vehicles_sim.bus.auth)")
    p.add_argument("--signing-key", type=Path, default=None,
                   help="MAVLink 2 signing key file (vehicles_sim.signing)")
    p.add_argument("--no-policy-agent", action="store_true",
                   help="the leader: its policy lives with the decision maker in swarmctl run")
    return p


def die_with_parent() -> None:
    """Ask Linux for SIGTERM when the process that started this one dies (even by SIGKILL),
    so a vehicle never outlives its `swarmctl run`; then check the parent is still there
    (it may have died before the request). Elsewhere a no-op."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    parent = os.getppid()
    libc = ctypes.CDLL(None, use_errno=True)
    pr_set_pdeathsig = 1
    libc.prctl(pr_set_pdeathsig, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != parent:
        sys.exit(0)


def main(argv: list[str] | None = None) -> None:
    from vehicles_sim import runner
    from vehicles_sim.bus.auth import BusCredentials
    from vehicles_sim.bus.config import client_config, peer_config
    from vehicles_sim.bus.policy_msg import load_key
    from vehicles_sim.bus.session import open_session
    from vehicles_sim.compute.vehicle import DnnSpec, VehicleCompute
    from vehicles_sim.signing import load_signing_key

    args = _parser().parse_args(argv)
    # Taken by sigwait below, never by a handler: a handler that sets an Event the main
    # thread waits on can run while that thread holds the Event's lock, and deadlocks
    # (a vehicle outlived its killed run 1 time in 8). Blocked before any thread starts,
    # so every thread inherits the mask and the signals stay pending for sigwait.
    signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    die_with_parent()
    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format=f"vehicle {args.index}: %(levelname)s %(message)s")
    lat, lon, alt = runner.parse_home(args.home)
    swarm = Swarm(SwarmConfig(
        vehicles=1, first_index=args.index, speedup=args.speedup, home=(lat, lon, alt),
        spacing_m=args.spacing, offboard_base_port=args.offboard_port,
        gcs_port=args.gcs_port, listen_base_port=0, params=runner.parse_params(args.param),
        signing_key=load_signing_key(args.signing_key) if args.signing_key else None))
    spec = DnnSpec(args.run, args.vehicles, args.model, args.input_size)
    key = load_key(args.policy_key) if args.policy_key else None
    auth = BusCredentials.load(args.bus_credentials) if args.bus_credentials else None
    config = (client_config(args.connect[0], auth=auth) if args.router
              else peer_config(args.listen, args.connect, auth=auth))
    session = open_session(config)
    swarm.start()
    compute = VehicleCompute(session, spec, args.index, {args.model: spec.build_model()}, key,
                             policy_agent=not args.no_policy_agent)
    print("ready", flush=True)
    try:
        signal.sigwait(STOP_SIGNALS)
    finally:
        compute.close()
        session.close()
        swarm.stop()


if __name__ == "__main__":
    main()
