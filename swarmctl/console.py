"""The one place the commands make their rich consoles and print their `--json` objects.

On a terminal rich wraps to the window, which reads well; into a pipe or a file it would
wrap at 80 columns, mid-phrase and mid-path, so `grep` and logs would see broken lines.
Off a terminal the console is therefore as wide as no line will reach: text is never
wrapped and tables are laid out at their natural width.
"""

from __future__ import annotations

import json

import click
from rich.console import Console

PIPE_WIDTH = 1_000_000
"""Width of a console that is not a terminal: longer than any line a command prints (the
order of a W = 5000 plan included); tables take only the width their cells need, so
nothing is padded to it."""


def make_console(stderr: bool = False, min_width: int | None = None) -> Console:
    """A console on stdout (or stderr) that wraps only on a terminal; `min_width` keeps a
    wide table from being squeezed into a narrow window."""
    console = Console(stderr=stderr)
    if not console.is_terminal:
        console.width = PIPE_WIDTH
    elif min_width is not None and console.width < min_width:
        console.width = min_width
    return console


def echo_json(document: object) -> None:
    """Print one JSON object on stdout: the whole of what a `--json` command writes there."""
    click.echo(json.dumps(document, indent=2))


def echo_json_line(document: object) -> None:
    """Print one JSON object as one line on stdout, flushed: for a command that reports as
    it goes (`swarmctl sim`), so a script reads each object when it comes."""
    click.echo(json.dumps(document))
