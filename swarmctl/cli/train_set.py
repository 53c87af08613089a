"""`swarmctl train-set`: the any-swarm policy (`policies.set_actor`) from a teacher, on a mix of
swarm sizes and DNNs."""

from __future__ import annotations

import csv
import shlex
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from swarmctl.errors import UserError

if TYPE_CHECKING:  # torch loads with policies: the command imports them when it runs
    from _typeshed import DataclassInstance
    from rich.progress import Progress
    from torch import nn

    from policies.actors import ActorKind
    from policies.set_actor import SetConfig
    from policies.set_rl import RoundLog
    from policies.set_train import FitLog

ALGOS: dict[str, ActorKind] = {"gdm-set": "diffusion", "mlp-set": "mlp",
                               "gdm-set-rl": "diffusion", "mlp-set-rl": "mlp"}
"""CLI name -> scorer kind; the -rl ones learn by reward alone (`policies.set_rl`)."""
LOG_NAME = "fit.csv"
RL_LOG_NAME = "rl.csv"


def parse_sizes(text: str, option: str = "--sizes", high: int = 64) -> tuple[int, ...]:
    """A comma list of swarm sizes from 2 to `high`, as `option` takes them."""
    try:
        sizes = tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise UserError(f"{option} {text}: a comma list of swarm sizes") from None
    if not sizes or any(not 2 <= n <= high for n in sizes):
        raise UserError(f"{option} {text}: swarm sizes from 2 to {high}")
    return sizes


@click.command("train-set")
@click.option("--algo", type=click.Choice(list(ALGOS)), default="gdm-set", show_default=True,
              help="gdm-set: the diffusion (GDM) scorer; mlp-set: an MLP scorer; -rl: the "
                   "same, learnt from the reward alone, with no teacher.")
@click.option("--rounds", type=click.IntRange(1), default=150, show_default=True,
              help="-rl only: rounds of rollouts and updates.")
@click.option("--decisions", type=click.IntRange(1), default=4000, show_default=True,
              help="Teacher-labelled decisions (states) to learn from.")
@click.option("--epochs", type=click.IntRange(1), default=25, show_default=True)
@click.option("--sizes", default=None,
              help="Swarm sizes the states are drawn from (the oracle teaches up to 12). "
                   "[default: 2-12,16,24,32; with -rl also 48,64]")
@click.option("--teacher-width", type=click.IntRange(1, 4096), default=32, show_default=True,
              help="Widest beam-search pass of the teacher beyond N = 12.")
@click.option("--steps", "diffusion_steps", type=click.IntRange(1, 100), default=5,
              show_default=True, help="T, denoising steps of the diffusion scorer.")
@click.option("--hidden", type=click.IntRange(4, 1024), default=64, show_default=True)
@click.option("--prior-estimate", type=click.IntRange(0, 1), default=0, show_default=True,
              help="The look-ahead estimate the score starts from: 0, one more stage sent "
                   "home; 1, the relaxed chain (decoder-only's).")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True)
@click.option("--out", type=click.Path(path_type=Path), required=True)
def train_set_cmd(algo: str, rounds: int, decisions: int, epochs: int, sizes: str | None,
                  teacher_width: int, diffusion_steps: int, hidden: int, prior_estimate: int,
                  seed: int, out: Path) -> None:
    """Label states with the teacher, then fit the scorer; writes policy.json,
    policy.safetensors and fit.csv (one row per epoch). With an -rl algo, no teacher: the
    scorer learns from the U its own pipelines reach (rl.csv, one row per round)."""

    from policies.set_actor import SetConfig, save_set_policy

    config = SetConfig(actor=ALGOS[algo], hidden=hidden, diffusion_steps=diffusion_steps,
                       prior_estimate=prior_estimate)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{out}: cannot create ({exc.strerror or exc})") from None
    made_by = "swarmctl " + shlex.join(sys.argv[1:]) if sys.argv[1:2] == ["train-set"] else ""
    start = time.perf_counter()
    if algo.endswith("-rl"):
        from policies.set_rl import RL_SIZES

        drawn = RL_SIZES if sizes is None else parse_sizes(sizes)
        scorer, extra = _reinforce(config, rounds, drawn, seed, out)
    else:
        from policies.set_train import TeacherSpec

        drawn = TeacherSpec().sizes if sizes is None else parse_sizes(sizes)
        scorer, extra = _imitate(config, decisions, epochs, drawn, teacher_width, seed, out)
    extra["wall_s"] = round(time.perf_counter() - start, 1)
    save_set_policy(out, scorer, config, algo, made_by, {**extra, "seed": seed})
    click.echo(f"wrote {out}/: policy.json, policy.safetensors, "
               f"{RL_LOG_NAME if algo.endswith('-rl') else LOG_NAME} "
               f"({time.perf_counter() - start:.0f} s)")


def _progress() -> Progress:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TextColumn("{task.fields[note]}"), TimeElapsedColumn())


def _imitate(config: SetConfig, decisions: int, epochs: int, sizes: tuple[int, ...],
             teacher_width: int, seed: int, out: Path) -> tuple[nn.Module, dict[str, Any]]:
    """The scorer fitted to the teacher's moves, and what policy.json says of its data."""
    from policies.set_train import TeacherSpec, collect, fit

    spec = replace(TeacherSpec(), sizes=sizes, search_width=teacher_width)
    with _progress() as progress:
        label = progress.add_task("teacher", total=decisions, note="")
        steps = collect(spec, decisions, seed,
                        lambda k: progress.update(label, completed=k + 1))
        progress.update(label, note=f"{len(steps)} steps")
        epoch_bar = progress.add_task("fit", total=epochs, note="")
        logs: list[FitLog] = []

        def shown(log: FitLog) -> None:
            logs.append(log)
            progress.update(epoch_bar, completed=log.epoch + 1,
                            note=f"loss {log.loss:.3f}, teacher's move {100 * log.accuracy:.1f} %")

        scorer, _ = fit(steps, config, epochs, seed, on_epoch=shown)
    _write_csv(out / LOG_NAME, logs)
    teacher = {"sizes": list(spec.sizes), "models": [list(m) for m in spec.models],
               "oracle_max_uavs": spec.oracle_max_uavs, "search_width": teacher_width}
    return scorer, {"teacher": teacher, "decisions": decisions, "steps": len(steps),
                    "epochs": epochs}


def _reinforce(config: SetConfig, rounds: int, sizes: tuple[int, ...], seed: int, out: Path
               ) -> tuple[nn.Module, dict[str, Any]]:
    """The scorer learnt by reward alone, and what policy.json says of how."""
    from policies.set_rl import RLConfig, train_rl

    rl = RLConfig(rounds=rounds, sizes=sizes)
    with _progress() as progress:
        bar = progress.add_task("rounds", total=rounds, note="")
        logs: list[RoundLog] = []

        def shown(log: RoundLog) -> None:
            logs.append(log)
            note = f"gain over nothing {log.gain:.4f}"
            if log.validation_gain == log.validation_gain:
                note += f", validation {log.validation_gain:.4f}"
            progress.update(bar, completed=log.round + 1, note=note)

        scorer, _ = train_rl(rl, config, seed, on_round=shown)
    _write_csv(out / RL_LOG_NAME, logs)
    learner = {k: v for k, v in asdict(rl).items() if k not in ("sizes", "models")}
    return scorer, {"teacher": None, "rl": learner, "sizes": list(sizes),
                    "models": [list(m) for m in rl.models]}


def _write_csv(path: Path, logs: Sequence[DataclassInstance]) -> None:
    rows = [asdict(log) for log in logs]
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, list(rows[0]) if rows else [])
        writer.writeheader()
        writer.writerows(rows)


def register(app: click.Group, bench: click.Group) -> None:
    app.add_command(train_set_cmd)
