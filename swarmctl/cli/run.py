"""`swarmctl run FILE`: plan, upload, fly, report."""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from types import FrameType
from typing import IO, TYPE_CHECKING

import click
from rich.console import Console
from rich.markup import escape

from swarmctl.console import echo_json, make_console
from swarmctl.errors import UserError

if TYPE_CHECKING:  # the command's imports are lazy, to keep `swarmctl --help` fast
    from swarmctl.dnn.nodes import NodesRequest
    from swarmctl.dnn.setup import DnnRun
    from swarmctl.flight.controller import Controller, FlightRecord
    from swarmctl.flight.report import Report
    from swarmctl.flight.run import RunOptions
    from swarmctl.mission.files import Mission
    from swarmctl.mission.route import Route
    from swarmctl.view.server import ViewServer


def _route(mission: Mission, route_file: Path | None) -> Route:
    from swarmctl.mission.plan_files import import_route
    from swarmctl.planner.routes import plan

    return import_route(route_file, mission) if route_file else plan(mission)


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
OUT_LOCK = ".swarmctl-run.lock"


def _hold_out_dir(out: Path) -> IO[str]:
    """An exclusive lock on `out` for this run (flock on a file in it, released when the
    process ends however it ends): a second run on the same --out is refused instead of
    both writing the same report."""
    import fcntl

    fh = (out / OUT_LOCK).open("a+")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        fh.seek(0)
        holder = fh.read().strip() or "another process"
        fh.close()
        raise UserError(f"{out}: another swarmctl run ({holder}) is writing there; pick "
                        "another --out or wait for it") from None
    fh.truncate(0)
    fh.write(f"pid {os.getpid()}\n")
    fh.flush()
    return fh


def _terminate_as_interrupt(signum: int, frame: FrameType | None) -> None:
    """SIGTERM outside the flight (planning, starting vehicles): unwind as Ctrl-C does, so
    the vehicle processes are stopped on the way out instead of left behind."""
    raise KeyboardInterrupt


async def _fly(mission: Mission, route: Route, opts: RunOptions, console: Console, out: Path,
               dnn: DnnRun | None = None, web_view: str | None = None) -> FlightRecord:
    """Fly with the live view; the first Ctrl-C sends everyone home, the second gives up.

    With a DNN stage, every vehicle must be on the bus before the flight starts, and the
    stage's summary joins the record. The browser view's snapshot is kept in OUT/live.json
    while the flight runs (`swarmctl view OUT --attach`); `web_view` ([HOST:]PORT) also
    serves the view (swarmctl.view) on this loop until the flight ends."""
    from swarmctl.flight.controller import TargetHook
    from swarmctl.flight.live_view import LiveView
    from swarmctl.flight.run import execute
    from swarmctl.view.live import LiveSource, open_live_view
    from swarmctl.view.live_file import LIVE_FILE, LiveFileWriter

    stage = dnn.stage if dnn is not None else None
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    main = asyncio.current_task()

    def on_sigint() -> None:
        if stop.is_set() and main is not None:
            main.cancel()
        stop.set()

    for sig in STOP_SIGNALS:  # SIGTERM (a service manager, kill) stops the run as Ctrl-C does
        loop.add_signal_handler(sig, on_sigint)
    views: list[LiveView] = []

    async def refresh() -> None:
        while True:
            for view in views:
                view.refresh()
            await asyncio.sleep(0.25)

    web: ViewServer | None = None
    source = LiveSource(stage)
    live_file = LiveFileWriter(source.recent, out / LIVE_FILE)  # the server's, when it has one
    (out / LIVE_FILE).unlink(missing_ok=True)  # an earlier run's, ended: not this one

    def ready(controller: Controller) -> None:
        source.record = controller.record
        view = LiveView(controller.record, console)
        view.__enter__()
        controller.notify = view.line
        if stage is not None:  # the stage's own lines (a vehicle left, a task lost) too
            stage.notify = view.line
        views.append(view)

    refresher = loop.create_task(refresh())
    writer = loop.create_task(live_file.run())
    try:
        if web_view is not None:
            web = await open_live_view(web_view, source)
            console.print(f"view: {web.url}", highlight=False, markup=False)
        hooks: list[TargetHook] = []
        if stage is not None:
            try:
                await stage.wait_ready()
            except TimeoutError as exc:
                raise UserError(f"DNN stage: {exc}") from None
            hooks.append(stage.on_target)
        record = await execute(mission, route, opts, hooks=hooks, stop=stop,
                               controller_ready=ready)
        if stage is not None:
            record.dnn = stage.summary()
        return record
    finally:
        source.ended = True  # the last snapshot, in the file and to every page
        writer.cancel()
        with contextlib.suppress(OSError):
            live_file.write()  # the last snapshot, marked ended
        if web is not None:
            await web.close()
        refresher.cancel()
        for sig in STOP_SIGNALS:
            loop.remove_signal_handler(sig)
        signal.signal(signal.SIGTERM, _terminate_as_interrupt)  # removal left the default
        for view in views:
            view.__exit__(None, None, None)


@click.command("run")
@click.argument("file", type=click.Path(path_type=Path))
@click.option("--speedup", type=click.FloatRange(1.0, 200.0), default=50.0, show_default=True,
              help="Simulated seconds per wall second (embedded vehicles; with --attach, "
              "the speed-up they run at, which sizes the timeouts).")
@click.option("--out", type=click.Path(path_type=Path), default=Path("out/run"),
              show_default=True, help="Directory for report.json, flight.tlog, flight.png.")
@click.option("--attach", is_flag=True,
              help="Fly vehicles that already run (e.g. `swarmctl sim`) instead of starting them.")
@click.option("--vehicles-base-port", "base_port", type=click.IntRange(1, 65535), default=None,
              help="Vehicle i sends its offboard stream to PORT+i (default: free ports; "
              "14540 with --attach).")
@click.option("--gcs-port", type=click.IntRange(1, 65535), default=None,
              help="Ground-station port every vehicle also sends to (default: free; 14550 "
              "with --attach).")
@click.option("--route", "route_file", type=click.Path(path_type=Path), default=None,
              help="Fly this QGC .plan / WPL file's waypoint order instead of planning.")
@click.option("--battery-wh", type=click.FloatRange(0.01, 10000.0), default=None,
              help="Battery of the embedded vehicles, Wh (default: the vehicles' 100 Wh).")
@click.option("--processes", is_flag=True,
              help="One OS process per vehicle (MAVLink endpoint + compute node).")
@click.option("--ready-timeout", type=click.FloatRange(1.0, 3600.0), default=None,
              metavar="S", help="With --processes: how long to wait for every vehicle process "
              "to be ready (default: 60 s + 1 s per vehicle).")
@click.option("--nodes", is_flag=True,
              help="Fly the vehicles that `swarmctl node` processes announce on the --connect "
              "router instead of starting any; every DNN stage runs on them (docs/deploy.md).")
@click.option("--nodes-timeout", type=click.FloatRange(0.1, 3600.0), default=30.0,
              show_default=True, metavar="S",
              help="With --nodes: how long to wait for the mission's vehicles to announce "
              "themselves.")
@click.option("--mavlink-host", default="127.0.0.1", show_default=True,
              help="Address this controller's MAVLink ports listen on (embedded vehicles "
              "too); with --nodes the vehicles are told to send there, so they must reach it.")
@click.option("--connect", default=None, metavar="tcp/HOST:PORT",
              help="Join this zenoh router instead of peer mode on loopback (overrides the "
              "mission's bus.connect).")
@click.option("--bus-credentials", type=click.Path(path_type=Path), default=None,
              help="With --connect: the router's user:password file (swarmctl router "
              "--credentials). Peer-mode runs draw their own.")
@click.option("--policy", default=None,
              help="Task-assignment policy: auto (the shipped GDM-MADDPG policy trained for "
              "this N and DNN, else the shipped any-swarm policy: gdm-set to N=12, mlp-set-rl "
              "beyond; report.json names it), "
              "greedy, decoder-only, search, oracle, ..., default, or a checkpoint directory."
              "  [default: auto]")
@click.option("--policy-key", type=click.Path(path_type=Path), default=None,
              help="HMAC key file that pushed policies must be signed with.")
@click.option("--dnn/--no-dnn", default=True, show_default=True,
              help="Run the DNN tasks over the zenoh bus at every target.")
@click.option("--force", is_flag=True,
              help="Fly even when the preflight fails (recorded in report.json).")
@click.option("--signing-key", type=click.Path(path_type=Path), default=None,
              help="MAVLink 2 signing: the vehicles' key file (64 hex digits, chmod 600, as "
              "`swarmctl sim --signing-key`). Everything sent is signed, everything unsigned "
              "or wrongly signed is dropped; embedded vehicles get the key too.")
@click.option("--view", "web_view", default=None, metavar="[HOST:]PORT",
              help="Serve the live view in a browser on PORT (127.0.0.1 unless HOST is "
              "named; read-only): docs/view.md.")
@click.option("--json", "as_json", is_flag=True,
              help="When the run ends, print report.json as one JSON object on stdout; the "
              "live view and the summary go to stderr.")
def run_cmd(file: Path, speedup: float, out: Path, attach: bool, base_port: int | None,
            gcs_port: int | None, route_file: Path | None, battery_wh: float | None,
            processes: bool, ready_timeout: float | None, nodes: bool, nodes_timeout: float,
            mavlink_host: str,
            connect: str | None, bus_credentials: Path | None, policy: str | None,
            policy_key: Path | None, dnn: bool, force: bool, signing_key: Path | None,
            web_view: str | None, as_json: bool) -> None:
    """Plan mission FILE, upload it to every vehicle over MAVLink, fly it and report.

    Before any vehicle arms, every one must answer and be at its home spot, on the ground,
    disarmed, with a 3D GPS fix, no failsafe and the charge the flight needs above its
    failsafe level. Exit code: 0 when every vehicle completed and every target was reached,
    1 when the mission failed, 2 for bad input, 3 when the preflight refused, 130 when
    interrupted (Ctrl-C, SIGTERM)."""
    from swarmctl.flight.run import RunOptions, write_outputs
    from swarmctl.mission.files import load_mission
    from swarmctl.mission.flight_energy import flight_energy
    from swarmctl.mission.plan_outputs import write_plan_outputs
    from swarmctl.planner.routes import plan
    from vehicles_sim.signing import load_signing_key

    signal.signal(signal.SIGTERM, _terminate_as_interrupt)
    mission = load_mission(file)
    try:
        key = load_signing_key(signing_key) if signing_key else None
    except ValueError as exc:
        raise UserError(str(exc)) from None
    t0 = time.perf_counter()
    route = _route(mission, route_file)
    planner_s = time.perf_counter() - t0
    try:
        out.mkdir(parents=True, exist_ok=True)
        lock = _hold_out_dir(out)
    except OSError as exc:
        raise UserError(f"{out}: cannot write ({exc.strerror or exc})") from None
    try:
        try:
            energy = flight_energy(route, mission, battery_wh if not (attach or nodes) else None)
            write_plan_outputs(out, mission, route, plan(mission, "greedy"), planner_s, energy)
        except OSError as exc:
            raise UserError(f"{out}: cannot write ({exc.strerror or exc})") from None
        console = make_console(stderr=as_json)
        if (warning := energy.warning()) is not None:
            console.print("[yellow]warning[/]: " + escape(warning), highlight=False)
        if processes and attach:
            raise UserError("--processes starts the vehicles, --attach flies running ones: "
                            "pick one")
        router = connect or mission.bus.connect
        if nodes and (processes or attach or router is None):
            raise UserError("--nodes flies the vehicles `swarmctl node` announces on a zenoh "
                            "router: give --connect tcp/HOST:PORT, and neither --processes "
                            "nor --attach")
        opts = RunOptions(speedup=speedup, attach=attach, base_port=base_port, gcs_port=gcs_port,
                          battery_wh=battery_wh, tlog=out / "flight.tlog", host=mavlink_host,
                          force=force, signing_key=key)
        request = None
        if nodes:
            opts, request = _nodes_request(mission, opts, nodes_timeout)
        with contextlib.ExitStack() as stack:
            stage = None
            if dnn and mission.bus.tasks_per_target:
                from swarmctl.dnn.setup import DEFAULT_POLICY, BusOptions, DnnRun

                bus = BusOptions(connect=router, policy=policy or DEFAULT_POLICY,
                                 policy_key=policy_key, processes=processes,
                                 credentials=bus_credentials, nodes=request)
                stage = stack.enter_context(DnnRun(mission, route, bus, out))
                if stage.not_learned:
                    console.print(f"[yellow]not deciding with a learned policy[/]: "
                                  f"{escape(stage.not_learned)}", highlight=False)
            joined = stage.nodes if stage is not None else None
            if request is not None and joined is None:
                from swarmctl.dnn.nodes import nodes_without_dnn

                assert router is not None
                joined = stack.enter_context(nodes_without_dnn(mission, router,
                                                               bus_credentials, request))
            for line in joined.describe() if joined is not None else ():
                console.print(line, highlight=False, markup=False)
            if processes:
                opts = stack.enter_context(_vehicle_processes(mission, opts, stage,
                                                              signing_key, ready_timeout))
            record = asyncio.run(_fly(mission, route, opts, console, out, stage, web_view))
        report = write_outputs(out, record, speedup)
        _print_summary(console, mission.name, report, out)
        if as_json:
            echo_json(report)
    finally:
        lock.close()
    if report["outcome"]["exit_code"]:
        raise click.exceptions.Exit(report["outcome"]["exit_code"])


def _print_summary(console: Console, name: str, report: Report, out: Path) -> None:
    """The run's closing lines: flight, DNN tasks, where the outputs are (user text is not
    markup)."""
    done = sum(v["status"] == "completed" for v in report["vehicles"].values())
    reached = sum(t["reached_s"] is not None for t in report["targets"])
    duration = report["duration_s"]
    simulated = "-" if duration is None else f"{duration:.1f}"
    console.print(
        f"{name}: {done}/{len(report['vehicles'])} vehicles completed, "
        f"{reached}/{len(report['targets'])} targets reached; the leader flew "
        f"{report['flown_distance_m'] / 1000:.3f} km of "
        f"{report['planned_distance_m'] / 1000:.3f} km planned; {simulated} s simulated in "
        f"{report['wall_s']:.1f} s" + (" (interrupted)" if report["interrupted"] else ""),
        highlight=False, markup=False)
    if "dnn" in report:
        d = report["dnn"]
        wall, aoi = d["latency_wall_mean_s"], d["aoi_model_mean_s"]
        console.print(
            f"DNN ({d['model']}, policy {d['policy']}"
            f"{'' if d['learned_policy'] else ', not learned'}): "
            f"{d['completed']}/{d['tasks']} tasks completed, {d['reassigned']} reassigned, "
            f"{d['lost']} lost; wall latency mean "
            f"{'-' if wall is None else f'{wall * 1000:.0f} ms'}, modelled AoI mean "
            f"{'-' if aoi is None else f'{aoi * 1000:.1f} ms'}", highlight=False, markup=False)
    if report["signing"]["signed"]:
        console.print(f"MAVLink 2 signed; {report['signing']['dropped']} frames dropped "
                      "(unsigned, signed with another key, or replayed)", highlight=False,
                      markup=False)
    result = report["outcome"]
    colour = "green" if result["result"] == "success" else "red"
    console.print(f"[bold {colour}]{result['result'].replace('_', ' ')}[/] (exit code "
                  f"{result['exit_code']})" + "".join(
                      f"\n  {escape(line)}" for line in result["reasons"]), highlight=False)
    console.print(f"wrote {out}/: report.json, flight.tlog, flight.png and the plan "
                  "(plan.json, route.png, mission.plan, mission.waypoints)", highlight=False,
                  markup=False)


def _nodes_request(mission: Mission, opts: RunOptions, timeout_s: float
                   ) -> tuple[RunOptions, NodesRequest]:
    """`--nodes`: the controller listens as `--attach` does, on free ports unless pinned,
    and the join tells every vehicle where (`swarmctl.dnn.nodes`)."""
    from dataclasses import replace

    from swarmctl.dnn.nodes import NodesRequest
    from swarmctl.flight.run import listening_ports

    if opts.host in ("0.0.0.0", "::", ""):
        raise UserError(f"--mavlink-host {opts.host!r}: with --nodes, name the address the "
                        "vehicles send to (this host's address on their network)")
    base, gcs = listening_ports(mission.swarm.vehicles, opts)
    return (replace(opts, attach=True, base_port=base, gcs_port=gcs),
            NodesRequest(timeout_s, opts.speedup, opts.host, base, gcs))


@contextlib.contextmanager
def _vehicle_processes(mission: Mission, opts: RunOptions, dnn: DnnRun | None,
                       signing_key: Path | None, ready_timeout: float | None
                       ) -> Iterator[RunOptions]:
    """Start one process per vehicle (`swarmctl.flight.processes`); yield the options that attach
    to them, on the ports picked once every vehicle was up."""
    from dataclasses import replace

    from swarmctl.flight.processes import FleetLayout, VehicleProcesses
    from swarmctl.flight.run import PARKING_SPACING_M
    from vehicles_sim.bus.config import free_tcp_endpoint
    from vehicles_sim.params import battery_params

    n = mission.swarm.vehicles
    o = mission.origin
    layout = FleetLayout(
        run=dnn.spec.run if dnn else "no-dnn", vehicles=n, home=(o.lat, o.lon, o.alt_m),
        spacing_m=PARKING_SPACING_M, speedup=opts.speedup, offboard_base_port=opts.base_port,
        gcs_port=opts.gcs_port, controller_host=opts.host,
        hub=dnn.hub if dnn else free_tcp_endpoint(),
        router=bool(dnn and dnn.opts.connect),
        model=mission.bus.model, input_size=mission.bus.input_size,
        policy_key=dnn.opts.policy_key if dnn else None,
        credentials=dnn.credentials.path if dnn and dnn.credentials else None,
        signing_key=signing_key,
        params=tuple(f"{k}={v:g}" for k, v in battery_params(opts.battery_wh).items())
        if opts.battery_wh else ())
    with VehicleProcesses(layout, ready_timeout) as procs:
        click.echo(f"{n} vehicle processes ready in {procs.startup_s:.1f} s", err=True)
        yield replace(opts, attach=True, base_port=procs.base_port, gcs_port=procs.gcs_port)


def register(app: click.Group, bench: click.Group) -> None:
    app.add_command(run_cmd)
