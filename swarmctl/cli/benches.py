"""`swarmctl bench ...`: the commands of `swarmctl.bench`, registered under the bench group.

Each command module there has `register(app, bench)`, as the modules here do; the harnesses
beside them (torch, zenoh, subprocesses) are imported inside the commands only, so they are
listed by name rather than found by importing the whole package.
"""

from __future__ import annotations

import importlib

import click

COMMANDS = ("bus", "decision", "oracle", "planner", "policy", "processes", "run", "set_actors",
            "sim")
"""The modules of `swarmctl.bench` that define a `swarmctl bench` command."""


def register(app: click.Group, bench: click.Group) -> None:
    for name in COMMANDS:
        importlib.import_module(f"swarmctl.bench.{name}").register(app, bench)
