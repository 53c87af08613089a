"""`swarmctl validate FILE`: check a mission file against the schema."""

from __future__ import annotations

from pathlib import Path

import click
from rich.console import Console
from rich.markup import escape


@click.command("validate")
@click.argument("file", type=click.Path(path_type=Path))
def validate(file: Path) -> None:
    """Check a mission FILE; exit code 2 with one message naming file, field and line."""
    from swarmctl.mission import load_mission

    mission = load_mission(file)
    total = sum(t.task_gb for t in mission.targets)
    Console().print(
        f"[green]ok[/] {escape(str(file))}: '{escape(mission.name)}', "
        f"{len(mission.targets)} targets ({total:.1f} GB), {mission.swarm.vehicles} vehicles, "
        f"planner {mission.planner.method}",
        highlight=False,
    )


def register(app: click.Group, bench: click.Group) -> None:
    app.add_command(validate)
