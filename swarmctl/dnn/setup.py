"""Sets up the DNN stage of one `swarmctl run`: the leader's session, policy and vehicles.

The leader's decision maker runs in the `swarmctl run` process (the leader's onboard
computer): its peer session is the hub every vehicle links to (or it is a client of a
router), it holds the leader's `PolicySlot` and answers pushes for vehicle 0. In-process
runs add the vehicles' compute nodes here (`InProcessFleet`); with `--processes` they are
the vehicle processes, with `--nodes` the `swarmctl node` vehicles found on the router
(`swarmctl.dnn.nodes`). `bus.json` in the output directory tells `swarmctl policy` where the
run is.
"""

from __future__ import annotations

import functools
import json
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from swarmctl.dnn.nodes import NodesRequest
from swarmctl.dnn.session import open_bus, run_name
from swarmctl.dnn.stage import DnnStage, Notify
from swarmctl.dnn.tasks import TaskStream
from swarmctl.errors import UserError
from swarmctl.mission.files import Mission
from swarmctl.mission.route import Route

if TYPE_CHECKING:
    from policies.env.swarm_env import SwarmEnv
    from policies.policy import Policy
    from swarmctl.dnn.nodes import JoinedNodes
    from vehicles_sim.bus.auth import BusCredentials

DEFAULT_POLICY = "auto"
"""The policy a run decides with: the shipped GDM-MADDPG policy trained for this swarm (its N
and DNN), else a shipped any-swarm policy (`ANY_SWARM_POLICY` up to the largest N its teacher
solved exactly, `LARGE_SWARM_POLICY` beyond). Only when none of them is installed does it
decide with the pipeline decoder without weights, and the terminal and the report say so."""
FALLBACK_POLICY = "decoder-only"
ANY_SWARM_POLICY = "gdm-set"
"""The shipped policy for any N and DNN (`policies.set_actor`) that imitated the exact oracle:
`auto` takes it where no policy was trained for the mission's own swarm, up to the largest N
that oracle taught it."""
LARGE_SWARM_POLICY = "mlp-set-rl"
"""The shipped any-swarm policy learnt by reward alone at N up to 64: `auto` takes it beyond
`ANY_SWARM_POLICY`'s exact sizes, where the imitated policy has no exact teacher and this one
is the fastest learned one to decide (docs/learning.md)."""
BUS_FILE = "bus.json"


def shipped_policy_for(n_uavs: int, model: str, input_size: int) -> str | None:
    """The shipped GDM-MADDPG policy (`default` first) trained for this N and DNN, if any."""
    from policies.checkpoint import DEFAULT_POLICY as SHIPPED_DEFAULT
    from policies.checkpoint import read_policy_meta

    names = _fixed_size_shipped()
    names.sort(key=lambda name: name != SHIPPED_DEFAULT)
    for name in names:
        meta = read_policy_meta(name)
        env = meta.env
        if (meta.algo == "gdm-maddpg" and env.get("n_uavs") == n_uavs
                and env.get("model") == model and env.get("input_size") == input_size):
            return name
    return None


@dataclass(frozen=True)
class PolicyChoice:
    policy: Policy
    name: str
    not_learned: str | None = None
    """Why the run decides without a learned policy; None when it uses one."""


def _fixed_size_shipped() -> list[str]:
    """Names of the shipped policies whose observation is sized by the swarm."""
    from policies.checkpoint import POLICY_META, PRETRAINED_DIR
    from policies.set_actor import is_set_policy

    return sorted(p.parent.name for p in PRETRAINED_DIR.glob(f"*/{POLICY_META}")
                  if not is_set_policy(p.parent))


def make_policy(name: str, env: SwarmEnv) -> PolicyChoice:
    """A baseline by name (it reads the env's exact state), `auto`, or a checkpoint, refused
    with a clear message when it was trained for another swarm."""
    from policies.baselines import BASELINES
    from policies.checkpoint import load_policy, read_policy_meta, resolve_policy_dir
    from policies.set_actor import is_set_policy, load_set_policy

    n_uavs = env.config.system.n_uavs
    (model, input_size), = env.config.models
    if name == DEFAULT_POLICY:
        shipped = shipped_policy_for(n_uavs, model, input_size) or any_swarm_policy(n_uavs)
        if shipped is None:
            return PolicyChoice(BASELINES[FALLBACK_POLICY](env), FALLBACK_POLICY,
                                f"no shipped learned policy for N={n_uavs}, {model}@{input_size}"
                                f" ({shipped_swarms()}; neither {ANY_SWARM_POLICY} nor "
                                f"{LARGE_SWARM_POLICY} is installed); --policy auto decides "
                                f"with {FALLBACK_POLICY}, the pipeline decoder without weights")
        name = shipped
    if name in BASELINES:
        return PolicyChoice(BASELINES[name](env), name, f"--policy {name} is a baseline")
    directory = resolve_policy_dir(name)
    if is_set_policy(directory):
        return PolicyChoice(load_set_policy(directory).bound(env), name)
    try:
        meta = read_policy_meta(name)
    except FileNotFoundError as exc:
        raise UserError(f"--policy {name}: {exc}") from None
    trained = (meta.env.get("n_uavs"), meta.env.get("model"), meta.env.get("input_size"))
    if trained != (n_uavs, model, input_size):
        raise UserError(f"--policy {name}: trained for N={trained[0]}, {trained[1]}@{trained[2]};"
                        f" this mission flies N={n_uavs}, {model}@{input_size}")
    return PolicyChoice(load_policy(name, env), name)


def any_swarm_policy(n_uavs: int) -> str | None:
    """The shipped any-swarm policy `auto` takes at this N, or None if it is not installed."""
    from policies.checkpoint import resolve_policy_dir
    from policies.set_actor import is_set_policy, set_policy_exact_up_to

    exact_up_to = set_policy_exact_up_to(resolve_policy_dir(ANY_SWARM_POLICY))
    if exact_up_to is not None and n_uavs <= exact_up_to:
        return ANY_SWARM_POLICY
    return LARGE_SWARM_POLICY if is_set_policy(resolve_policy_dir(LARGE_SWARM_POLICY)) else None


def shipped_swarms() -> str:
    """The swarms the shipped GDM-MADDPG policies were trained for, as one phrase."""
    from policies.checkpoint import read_policy_meta

    swarms = sorted({(m.env.get("n_uavs"), m.env.get("model"), m.env.get("input_size"))
                     for m in map(read_policy_meta, _fixed_size_shipped())
                     if m.algo == "gdm-maddpg"})
    return "shipped: " + ", ".join(f"N={n} {m}@{s}" for n, m, s in swarms)


@dataclass(frozen=True)
class BusOptions:
    connect: str | None = None
    """A router's endpoint; None = peer mode on loopback with this process as the hub."""
    policy: str = DEFAULT_POLICY
    policy_key: Path | None = None
    processes: bool = False
    credentials: Path | None = None
    """With `connect`: the router's bus credentials (`swarmctl router --credentials`). In
    peer mode every run draws its own (`vehicles_sim.bus.auth`)."""
    nodes: NodesRequest | None = None
    """Fly the `swarmctl node` vehicles on the router (`--nodes`): no compute node here."""


class DnnRun:
    """Context manager: the stage, ready to hook into the controller, and its teardown."""

    def __init__(self, mission: Mission, route: Route, opts: BusOptions, out: Path,
                 notify: Notify | None = None):
        self.mission, self.route, self.opts, self.out = mission, route, opts, out
        self.notify = notify or (lambda line: None)
        self._stack = ExitStack()
        self.stage: DnnStage | None = None
        self.hub = ""
        self.not_learned: str | None = None
        """Why the run decides without a learned policy, once entered (None: it uses one)."""
        self.credentials: BusCredentials | None = None
        """The run's `BusCredentials` (None: a router run without them, unauthenticated)."""
        self.nodes: JoinedNodes | None = None
        """The `swarmctl node` vehicles flown (`swarmctl.dnn.nodes.JoinedNodes`), with --nodes."""

    def __enter__(self) -> DnnRun:
        try:
            self._open()
        except BaseException:  # a refusal half-way (a policy, the nodes) closes what opened
            self._stack.close()
            raise
        return self

    def _open(self) -> None:
        from swarmctl.dnn.nodes import JoinedNodes, refuse_if_announced
        from vehicles_sim.bus.auth import BusCredentials
        from vehicles_sim.bus.config import client_config, free_tcp_endpoint, peer_config
        from vehicles_sim.bus.nodes import DnnJoin
        from vehicles_sim.bus.policy_msg import PolicySlot, load_key
        from vehicles_sim.compute.actor_weights import policy_from_weights
        from vehicles_sim.compute.fleet import InProcessFleet
        from vehicles_sim.compute.policy_agent import PolicyAgent
        from vehicles_sim.compute.vehicle_compute import BUILTIN_VERSION, DnnSpec

        m, o = self.mission, self.opts
        try:
            key = load_key(o.policy_key) if o.policy_key else None
            self.hub = o.connect or free_tcp_endpoint()
            if o.connect is None:
                self.credentials = BusCredentials.generate(self.out)
            elif o.credentials is not None:
                self.credentials = BusCredentials.load(o.credentials)
            auth = self.credentials
            config = (client_config(self.hub, auth=auth) if o.connect
                      else peer_config(self.hub, auth=auth))
        except (ValueError, OSError) as exc:
            raise UserError(str(exc)) from None
        spec = DnnSpec(run_name(m), m.swarm.vehicles, m.bus.model, m.bus.input_size)
        self.spec, self.key = spec, key
        session = open_bus(config, self.hub)
        self._stack.callback(session.close)
        if o.nodes is not None:  # before the policy loads: a missing vehicle fails fast
            self.nodes = self._stack.enter_context(JoinedNodes(
                session, spec.run, m.swarm.vehicles, o.nodes,
                DnnJoin(model=spec.model, input_size=spec.input_size)))
        elif not o.processes and o.connect is not None:
            refuse_if_announced(session, range(m.swarm.vehicles))
        stream = TaskStream(self.route, m.swarm.vehicles, m.speed_mps, spec.model,
                            spec.input_size)
        choice = make_policy(o.policy, stream.env)
        policy, self.policy_name, self.not_learned = choice.policy, choice.name, choice.not_learned
        slot = PolicySlot(BUILTIN_VERSION, policy)
        agent = PolicyAgent(session, spec.run, 0, slot, key, *spec.shapes,
                            build=functools.partial(policy_from_weights, env=stream.env))
        self._stack.callback(agent.close)
        if o.nodes is None and not o.processes:
            fleet = InProcessFleet(spec, range(m.swarm.vehicles), self.hub, key,
                                   router=o.connect is not None, auth=self.credentials)
            self._stack.callback(fleet.close)
        stage = DnnStage(session, spec, stream, slot, tasks_per_target=m.bus.tasks_per_target,
                         policy_name=self.policy_name, not_learned=choice.not_learned,
                         notify=self.notify)
        stage.resend_policy = lambda: agent.accepted
        self._stack.callback(stage.close)  # before the fleet: its tokens' goodbyes are no news
        self.stage = stage
        self._write_bus_file()

    def _write_bus_file(self) -> None:
        try:
            (self.out / BUS_FILE).write_text(json.dumps(
                {"run": self.spec.run, "connect": self.hub,
                 "router": self.opts.connect is not None,
                 "vehicles": list(range(self.mission.swarm.vehicles)),
                 "credentials": None if self.credentials is None
                 else str(self.credentials.path.resolve())}) + "\n")
        except OSError as exc:
            raise UserError(f"{self.out}: cannot write {BUS_FILE} ({exc.strerror})") from None

    def __exit__(self, *exc: object) -> None:
        self._stack.close()
