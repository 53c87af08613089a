"""`swarmctl validate FILE`: check a mission file against the schema."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, TypedDict

import click
from rich.markup import escape

from swarmctl.console import echo_json, make_console
from swarmctl.errors import MissionFileError

if TYPE_CHECKING:
    from swarmctl.mission.files import Mission


@click.command("validate")
@click.argument("file", type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON object on stdout, for an invalid file too (exit code 2).")
def validate(file: Path, as_json: bool) -> None:
    """Check a mission FILE; exit code 2 with one message naming file, field and line."""
    from swarmctl.mission.files import load_mission

    try:
        mission = load_mission(file)
    except MissionFileError as exc:
        if not as_json:
            raise
        echo_json({"file": str(file), "valid": False, "error": str(exc), "field": exc.field,
                   "line": exc.line})
        raise click.exceptions.Exit(exc.exit_code) from None
    summary = _summary(file, mission)
    if as_json:
        echo_json(summary)
        return
    make_console().print(
        f"[green]ok[/] {escape(str(file))}: '{escape(mission.name)}', "
        f"{summary['targets']} targets ({summary['task_gb']:.1f} GB), "
        f"{summary['vehicles']} vehicles, planner {summary['planner']}", highlight=False)


class Summary(TypedDict):
    """`swarmctl validate --json`."""

    file: str
    valid: bool
    mission: str
    targets: int
    task_gb: float
    vehicles: int
    planner: str


def _summary(file: Path, mission: Mission) -> Summary:
    """What the one line says, as the `--json` object (docs/mission-files.md)."""
    return {"file": str(file), "valid": True, "mission": mission.name,
            "targets": len(mission.targets),
            "task_gb": round(sum(t.task_gb for t in mission.targets), 6),
            "vehicles": mission.swarm.vehicles, "planner": mission.planner.method}


def register(app: click.Group, bench: click.Group) -> None:
    app.add_command(validate)
