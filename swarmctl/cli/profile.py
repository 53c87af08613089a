"""`swarmctl profile MODEL`: per-block compute and cut sizes of a task model (the paper's Fig. 2).

The profile is measured fresh from the torch modules (on torch's meta device, so it takes well
under a second); `--write` ships it as the JSON that the environment and the oracle read.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import click
from rich.table import Table

from swarmctl.console import make_console
from swarmctl.errors import UserError

if TYPE_CHECKING:
    from policies.profile import ModelProfile


@click.command("profile")
@click.argument("model")
@click.option("--input", "input_size", type=int, default=None,
              help="Square input side in pixels (default: the model's nominal size, 640 for "
              "yolov5s, 224 for alexnet and vgg16; `swarmctl run` runs the size of the "
              "mission's bus.input_size, yolov5s at 320 in the demo).")
@click.option("--json", "as_json", is_flag=True, help="Print the profile as one JSON object.")
@click.option("--plot", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write a PNG of FLOPs and output size per block.")
@click.option("--write", is_flag=True, help="Ship it as policies/profiles/MODEL-INPUT.json.")
def profile(model: str, input_size: int | None, as_json: bool, plot: Path | None,
            write: bool) -> None:
    """Per-block FLOPs, parameters, output and cut bytes of MODEL (alexnet, vgg16, yolov5s)."""
    from policies.profile import measure_profile, write_profile

    try:
        prof = measure_profile(model, input_size)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if plot is not None:
        _plot(prof, plot)
    if write:
        path = write_profile(prof)
        make_console(stderr=True).print(f"wrote {path}", highlight=False)
    if as_json:
        click.echo(json.dumps(_as_dict(prof), indent=1))
    else:
        make_console().print(_table(prof))


def _as_dict(prof: ModelProfile) -> dict[str, object]:
    from dataclasses import asdict

    return {
        "model": prof.model,
        "input": prof.input_size,
        "input_bytes": prof.input_bytes,
        "total_flops": prof.total_flops,
        "total_params": prof.total_params,
        "blocks": [asdict(b) for b in prof.blocks],
    }


def _table(prof: ModelProfile) -> Table:
    from policies.profile import PUBLISHED

    table = Table(title=f"{prof.model} @ {prof.input_size}x{prof.input_size}, batch 1, float32")
    for col in ("#", "block", "MFLOPs", "params", "out KiB", "cut KiB", "cum FLOPs %"):
        table.add_column(col, justify="left" if col == "block" else "right")
    total = prof.total_flops or 1
    done = 0
    for j, b in enumerate(prof.blocks):
        done += b.flops
        table.add_row(str(j), b.name, f"{b.flops / 1e6:,.1f}", f"{b.params:,}",
                      f"{b.out_bytes / 1024:,.0f}", f"{b.cut_bytes / 1024:,.0f}",
                      f"{100 * done / total:.1f}")
    table.caption = (f"total {prof.total_flops / 1e9:.3f} GFLOP "
                     f"({prof.total_flops / 2e9:.3f} GMAC), {prof.total_params / 1e6:.3f} M params")
    published = PUBLISHED.get((prof.model, prof.input_size))
    if published is not None:
        flops_err = 100 * (prof.total_flops / published.flops - 1)
        params_err = 100 * (prof.total_params / published.params - 1)
        table.caption += (
            f"; published {published.compute / 1e9:g} G{published.unit} ({flops_err:+.2f} %), "
            f"{published.params / 1e6:g} M ({params_err:+.2f} %)"
        )
    return table


def _plot(prof: ModelProfile, path: Path) -> None:
    """Compute (bars, left axis) and output size (line, right axis) per block, like Fig. 2."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = range(prof.num_blocks)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.38 * prof.num_blocks + 2), 4.2))
    ax.bar(x, [b.flops / 1e9 for b in prof.blocks], color="tab:blue", label="compute")
    ax.set_ylabel("compute (GFLOP)", color="tab:blue")
    ax.set_xticks(list(x), [b.name for b in prof.blocks], rotation=60, ha="right", fontsize=8)
    right = ax.twinx()
    right.plot(x, [b.out_bytes / 2**20 for b in prof.blocks], "o-", color="tab:red",
               label="block output")
    if any(b.cut_bytes != b.out_bytes for b in prof.blocks):
        right.plot(x, [b.cut_bytes / 2**20 for b in prof.blocks], "s--", color="tab:orange",
                   label="bytes crossing the cut")
    right.set_ylabel("output size (MiB)", color="tab:red")
    right.set_ylim(bottom=0)
    handles = ax.get_legend_handles_labels()[0] + right.get_legend_handles_labels()[0]
    ax.legend(handles=handles, loc="upper center", fontsize=8)
    ax.set_title(f"{prof.model} @ {prof.input_size}: compute and output size per block")
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=120)
    except OSError as exc:
        raise UserError(f"cannot write plot {path}: {exc.strerror}") from None
    finally:
        plt.close(fig)


def register(app: click.Group, bench: click.Group) -> None:
    app.add_command(profile)
