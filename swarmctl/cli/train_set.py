"""`swarmctl train-set`: the any-swarm policy (`policies.set_actor`) from a teacher, on a mix of
swarm sizes and DNNs."""

from __future__ import annotations

import csv
import shlex
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

import click

from swarmctl.errors import UserError

ALGOS = {"gdm-set": "diffusion", "mlp-set": "mlp"}
"""CLI name -> scorer kind."""
LOG_NAME = "fit.csv"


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
              help="gdm-set: the diffusion (GDM) scorer; mlp-set: an MLP scorer.")
@click.option("--decisions", type=click.IntRange(1), default=4000, show_default=True,
              help="Teacher-labelled decisions (states) to learn from.")
@click.option("--epochs", type=click.IntRange(1), default=25, show_default=True)
@click.option("--sizes", default="2,3,4,5,6,7,8,9,10,11,12,16,24,32", show_default=True,
              help="Swarm sizes the states are drawn from (the oracle teaches up to 12).")
@click.option("--teacher-width", type=click.IntRange(1, 4096), default=32, show_default=True,
              help="Widest beam-search pass of the teacher beyond N = 12.")
@click.option("--steps", "diffusion_steps", type=click.IntRange(1, 100), default=5,
              show_default=True, help="T, denoising steps of the diffusion scorer.")
@click.option("--hidden", type=click.IntRange(4, 1024), default=64, show_default=True)
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True)
@click.option("--out", type=click.Path(path_type=Path), required=True)
def train_set_cmd(algo: str, decisions: int, epochs: int, sizes: str, teacher_width: int,
                  diffusion_steps: int, hidden: int, seed: int, out: Path) -> None:
    """Label states with the teacher, then fit the scorer; writes policy.json,
    policy.safetensors and fit.csv (one row per epoch)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from policies.set_actor import SetConfig, save_set_policy
    from policies.set_train import TeacherSpec, collect, fit

    spec = replace(TeacherSpec(), sizes=parse_sizes(sizes), search_width=teacher_width)
    config = SetConfig(actor=ALGOS[algo], hidden=hidden, diffusion_steps=diffusion_steps)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{out}: cannot create ({exc.strerror or exc})") from None
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TextColumn("{task.fields[note]}"), TimeElapsedColumn())
    start = time.perf_counter()
    with Progress(*columns) as progress:
        label = progress.add_task("teacher", total=decisions, note="")
        steps = collect(spec, decisions, seed,
                        lambda k: progress.update(label, completed=k + 1))
        progress.update(label, note=f"{len(steps)} steps")
        epoch_bar = progress.add_task("fit", total=epochs, note="")
        logs = []

        def shown(log) -> None:
            logs.append(log)
            progress.update(epoch_bar, completed=log.epoch + 1,
                            note=f"loss {log.loss:.3f}, teacher's move {100 * log.accuracy:.1f} %")

        scorer, _ = fit(steps, config, epochs, seed, on_epoch=shown)
    made_by = "swarmctl " + shlex.join(sys.argv[1:]) if sys.argv[1:2] == ["train-set"] else ""
    teacher = {"sizes": list(spec.sizes), "models": [list(m) for m in spec.models],
               "oracle_max_uavs": spec.oracle_max_uavs, "search_width": teacher_width}
    save_set_policy(out, scorer, config, algo, made_by,
                    {"teacher": teacher, "decisions": decisions, "steps": len(steps),
                     "epochs": epochs, "seed": seed,
                     "wall_s": round(time.perf_counter() - start, 1)})
    with (out / LOG_NAME).open("w", newline="") as fh:
        writer = csv.DictWriter(fh, ["epoch", "loss", "accuracy", "wall_s"])
        writer.writeheader()
        writer.writerows(asdict(log) for log in logs)
    click.echo(f"wrote {out}/: policy.json, policy.safetensors, {LOG_NAME} "
               f"({time.perf_counter() - start:.0f} s)")


def register(app: click.Group, bench: click.Group) -> None:
    app.add_command(train_set_cmd)
