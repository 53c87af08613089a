"""The `swarmctl` command line (click + rich).

Each module in this package that defines `register(app, bench)` contributes its commands
(and its `swarmctl bench ...` entries); they are found by name, so adding a command means
adding one module. Heavy imports (torch, zenoh, mavsdk) stay inside the command functions,
so `swarmctl --help` is fast.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys

import click
from rich.markup import escape

from swarmctl.console import make_console
from swarmctl.errors import UserError

err_console = make_console(stderr=True)


@click.group(name="swarmctl", context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="swarmctl")
def app() -> None:
    """Plan, fly and run split DNN inference on a simulated MAVLink UAV swarm."""


@app.group("bench")
def bench() -> None:
    """Benchmarks: each prints a table (and --json)."""


def _register_all() -> None:
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(app, bench)


_register_all()


def main(argv: list[str] | None = None) -> int:
    """Entry point: user errors print one line on stderr and exit with code 2."""
    from policies.process_setup import for_decisions

    for_decisions()  # decisions and trainings here, and the vehicles forked from here
    try:
        rc = app.main(args=argv, prog_name="swarmctl", standalone_mode=False)
    except UserError as exc:
        err_console.print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False,
                          soft_wrap=True, markup=True)
        rc = exc.exit_code
    except click.ClickException as exc:
        exc.show()
        rc = exc.exit_code
    except click.exceptions.Exit as exc:
        rc = exc.exit_code
    except (click.Abort, KeyboardInterrupt):
        err_console.print("interrupted")
        rc = 130
    rc = rc if isinstance(rc, int) else 0
    if argv is None:
        sys.exit(rc)
    return rc
