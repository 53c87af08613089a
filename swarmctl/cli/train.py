"""`swarmctl train`: GDM-MADDPG or MADDPG on the task-assignment environment (Algorithm 2)."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import shlex
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypedDict, TypeVar

import click

from swarmctl.errors import UserError

if TYPE_CHECKING:  # torch loads with policies: the command imports them when it runs
    from _typeshed import DataclassInstance

    from policies.actors import ActorKind
    from policies.runtime import Decoder
    from policies.train import EpisodeLog, TrainJob

C = TypeVar("C", bound="DataclassInstance")

ALGOS: dict[str, ActorKind] = {"gdm-maddpg": "diffusion", "maddpg": "mlp"}
"""CLI name -> actor kind."""
DEFAULT_EPISODES = 80
class SweepChanges(TypedDict, total=False):
    """The MADDPGConfig fields a Fig. 7 sweep varies."""

    lr_actor: float
    lr_critic: float
    batch_size: int


SWEEPS: dict[str, tuple[str, dict[str, SweepChanges]]] = {
    "lr": ("learning rate", {"1e-2": {"lr_actor": 1e-2, "lr_critic": 1e-2},
                             "1e-3": {"lr_actor": 1e-3, "lr_critic": 1e-3},
                             "1e-4": {"lr_actor": 1e-4, "lr_critic": 1e-4}}),
    "batch": ("batch size", {"128": {"batch_size": 128}, "256": {"batch_size": 256},
                             "512": {"batch_size": 512}}),
}
"""Fig. 7: sweep name -> (axis label, variant label -> MADDPGConfig changes)."""


def planned_route(mission_file: Path) -> tuple[int, tuple[tuple[float, float, float], ...]]:
    """(N, the planner's route as plain data) for a mission file: `policies` never plans."""
    from swarmctl.mission.files import load_mission
    from swarmctl.planner.routes import plan

    mission = load_mission(mission_file)
    route = plan(mission)
    return mission.swarm.vehicles, tuple((s.east_m, s.north_m, s.task_gb) for s in route.stops)


def parse_overrides(config: C, pairs: tuple[str, ...]) -> C:
    """Apply `field=value` pairs to a config dataclass, typed by the field's default."""
    fields = {f.name: f for f in dataclasses.fields(config)}
    changes: dict[str, Any] = {}
    for pair in pairs:
        name, sep, text = pair.partition("=")
        if not sep or name not in fields:
            raise UserError(f"--set {pair!r}: expected FIELD=VALUE with FIELD one of "
                            f"{', '.join(fields)}")
        kind = type(getattr(config, name))
        try:
            changes[name] = (text.lower() in ("1", "true", "yes")) if kind is bool else kind(text)
        except ValueError:
            raise UserError(f"--set {pair!r}: {text!r} is not a {kind.__name__}") from None
    return dataclasses.replace(config, **changes)


def model_option(text: str) -> tuple[str, int]:
    name, _, size = text.partition("-")
    from policies.profile import PROFILE_DIR

    if not (PROFILE_DIR / f"{name}-{size}.json").exists():
        known = sorted(p.stem for p in PROFILE_DIR.glob("*.json"))
        raise UserError(f"--model {text!r}: no profile; known: {', '.join(known)}")
    return name, int(size)


@click.command("train")
@click.option("--algo", type=click.Choice(list(ALGOS)), default="gdm-maddpg", show_default=True)
@click.option("--mission", type=click.Path(path_type=Path), default=None,
              help="Train on this mission's planned route (MADDPG+PP); default: random routes.")
@click.option("--episodes", type=click.IntRange(1), default=DEFAULT_EPISODES, show_default=True)
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True)
@click.option("--seeds", type=click.IntRange(1), default=1, show_default=True,
              help="Train seeds SEED..SEED+K-1, in parallel processes (out/seed-S each).")
@click.option("--model", default="yolov5s-640", show_default=True,
              help="DNN of the tasks (a shipped profile: alexnet-224, vgg16-224, yolov5s-640).")
@click.option("--steps", "diffusion_steps", type=click.IntRange(1, 100), default=5,
              show_default=True, help="T, denoising steps of the diffusion actor.")
@click.option("--expert", type=click.Choice(["none", "oracle"]), default="oracle",
              show_default=True,
              help="none: the paper's pure RL; oracle: the oracle's actions as Eq. 31's good "
                   "actions (Section 8's expert data set), the critic's -Q kept.")
@click.option("--decoder", type=click.Choice(["pipeline", "independent"]), default=None,
              help="pipeline: the agents decide in pipeline order with the system model's "
                   "stage terms and constraints (needs --expert oracle; its default); "
                   "independent: each agent's arg-max alone (the default with --expert none).")
@click.option("--threads", type=click.IntRange(1), default=1, show_default=True,
              help="torch threads per run (a seeded run repeats bit for bit at the same count).")
@click.option("--set", "overrides", multiple=True, metavar="FIELD=VALUE",
              help="Override a MADDPGConfig field (e.g. --set lr_actor=1e-2); repeatable.")
@click.option("--sweep", type=click.Choice(list(SWEEPS)), default=None,
              help="Fig. 7: train one run per learning rate (1e-2, 1e-3, 1e-4) or batch size "
                   "(128, 256, 512) in parallel, into out/<value>/, and plot out/fig7_<sweep>.png.")
@click.option("--resume", is_flag=True, help="Continue from the checkpoint in --out.")
@click.option("--out", type=click.Path(path_type=Path), required=True)
def train_cmd(algo: str, mission: Path | None, episodes: int, seed: int, seeds: int, model: str,
              diffusion_steps: int, expert: str, decoder: Decoder | None, threads: int,
              overrides: tuple[str, ...],
              sweep: str | None, resume: bool, out: Path) -> None:
    """Train a task-assignment policy; CSV log, safetensors checkpoints, resumable."""
    from policies.maddpg import MADDPGConfig, default_decoder
    from policies.train import EnvSpec, TrainJob

    model_name, input_size = model_option(model)
    n_uavs, route = (9, None) if mission is None else planned_route(mission)
    if n_uavs < 2:
        raise UserError(f"{mission}: task assignment needs a leader and a follower (N >= 2)")
    if decoder is None:
        decoder = default_decoder(expert)
    if decoder == "pipeline" and expert == "none":
        raise UserError("--decoder pipeline learns from the oracle's decoding steps: "
                        "use --expert oracle, or --decoder independent for pure RL")
    base = MADDPGConfig(actor=ALGOS[algo], diffusion_steps=diffusion_steps, expert=expert,
                        decoder=decoder)
    config = parse_overrides(base, overrides)
    name = "maddpg-pp" if algo == "maddpg" and route is not None else algo
    env = EnvSpec(n_uavs=n_uavs, model=model_name, input_size=input_size, route=route)
    made_by = "swarmctl " + shlex.join(sys.argv[1:]) if sys.argv[1:2] == ["train"] else ""
    if sweep is not None and seeds > 1:
        raise UserError("--sweep trains one seed per value; drop --seeds")
    variants = ({"": config} if sweep is None else
                {label: dataclasses.replace(config, **changes)
                 for label, changes in SWEEPS[sweep][1].items()})
    jobs = [TrainJob(algo=name, config=cfg, env=env, episodes=episodes, seed=s,
                     out_dir=out / label if seeds == 1 else out / label / f"seed-{s}",
                     resume=resume, made_by=made_by, threads=threads)
            for label, cfg in variants.items() for s in range(seed, seed + seeds)]
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{out}: cannot create ({exc.strerror or exc})") from None
    _run_with_progress(jobs)
    if sweep is not None:
        from policies.evaluate import plot_curves

        axis = SWEEPS[sweep][0]
        plot_curves({f"{axis} {label}": [out / label] for label in variants},
                    out / f"fig7_{sweep}.png", f"training reward by {axis} (Fig. 7)")
        click.echo(f"wrote {out / f'fig7_{sweep}.png'}")


def _run_with_progress(jobs: list[TrainJob]) -> None:
    """One bar per seed; several seeds run in spawned processes, one torch thread each."""
    import multiprocessing as mp
    import queue as queue_mod
    from concurrent.futures import ProcessPoolExecutor

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from policies.train import run_job

    columns = (TextColumn("{task.fields[label]}"), BarColumn(), MofNCompleteColumn(),
               TextColumn("reward {task.fields[reward]:>8.3f}"),
               TextColumn("utility {task.fields[utility]:>7.3f}"),
               TextColumn("{task.fields[update_ms]:>6.1f} ms/update"), TimeElapsedColumn())
    with Progress(*columns) as progress:
        tasks = {str(job.out_dir): progress.add_task(
            "train", total=job.episodes, label=job.out_dir.name, reward=float("nan"),
            utility=float("nan"), update_ms=float("nan")) for job in jobs}

        def show(key: str, log: EpisodeLog) -> None:
            progress.update(tasks[key], completed=log.episode + 1, reward=log.reward,
                            utility=log.utility, update_ms=log.update_ms)

        class Direct:
            def put(self, item: tuple[str, EpisodeLog], /) -> None:
                show(*item)

        if len(jobs) == 1:
            run_job(jobs[0], Direct())
            return
        ctx = mp.get_context("spawn")
        with ctx.Manager() as manager, ProcessPoolExecutor(
                max_workers=min(len(jobs), os.cpu_count() or 1), mp_context=ctx) as pool:
            updates = manager.Queue()
            futures = [pool.submit(run_job, job, updates) for job in jobs]
            while not all(f.done() for f in futures):
                with contextlib.suppress(queue_mod.Empty):
                    show(*updates.get(timeout=0.2))
            while not updates.empty():
                show(*updates.get())
            for f in futures:
                f.result()


def register(app: click.Group, bench: click.Group) -> None:
    app.add_command(train_cmd)
