"""`python -m vehicles_sim.compute`: one vehicle's compute node (and, with --policy-key, its
policy agent) as a process of its own, until killed.

It lives apart from `compute_node`, so the node no longer imports the bundle built on it
(`vehicle_compute`) back; the bundle is imported only with --policy-key, as before.
"""

from __future__ import annotations

import argparse
import threading
from pathlib import Path

import torch

from vehicles_sim.compute.compute_node import ComputeNode


def main(argv: list[str] | None = None) -> None:
    """`python -m vehicles_sim.compute`: one vehicle's compute node until killed."""
    from policies.models import build_model
    from policies.process_setup import for_decisions
    from vehicles_sim.bus.config import peer_config
    from vehicles_sim.bus.liveliness import declare_alive
    from vehicles_sim.bus.session import open_session

    for_decisions()  # its policy agent decides here
    parser = argparse.ArgumentParser(prog="python -m vehicles_sim.compute",
                                     description=main.__doc__)
    parser.add_argument("--run", required=True)
    parser.add_argument("--vehicle", type=int, required=True)
    parser.add_argument("--listen", required=True)
    parser.add_argument("--connect", action="append", default=[])
    parser.add_argument("--model", action="append", default=[],
                        help="NAME:INPUT_SIZE:SEED, e.g. yolov5s:640:0")
    parser.add_argument("--policy-key", type=Path, default=None,
                        help="also run a policy agent (the first --model sets its shapes)")
    parser.add_argument("--vehicles", type=int, default=0, help="N, with --policy-key")
    parser.add_argument("--threads", type=int, default=0,
                        help="torch intra-op threads (0: torch's default)")
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    models = {}
    for spec in args.model:
        name, size, seed = spec.split(":")
        models[name] = build_model(name, int(size), int(seed))
    session = open_session(peer_config(args.listen, args.connect))
    if args.policy_key is not None:
        from vehicles_sim.bus.policy_msg import load_key
        from vehicles_sim.compute.vehicle_compute import DnnSpec, VehicleCompute

        name, size, seed = args.model[0].split(":")
        spec = DnnSpec(args.run, args.vehicles, name, int(size), int(seed))
        vehicle = VehicleCompute(session, spec, args.vehicle, models, load_key(args.policy_key))
        close = vehicle.close
    else:
        node = ComputeNode(session, args.run, args.vehicle, models)
        token = declare_alive(session, args.run, args.vehicle)

        def close() -> None:
            token.undeclare()
            node.close()
    print("ready", flush=True)
    try:
        threading.Event().wait()
    finally:
        close()
        session.close()


if __name__ == "__main__":
    main()
