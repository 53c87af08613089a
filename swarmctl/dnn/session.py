"""A run's name on the bus and its zenoh session, for the DNN stage (`setup`) and for a run
that only joins `swarmctl node` vehicles (`nodes`)."""

from __future__ import annotations

import re
import secrets
from typing import TYPE_CHECKING, Any

from swarmctl.errors import UserError
from swarmctl.mission.files import Mission

if TYPE_CHECKING:
    import zenoh


def run_name(mission: Mission) -> str:
    """This run's bus name: the mission's name as one key chunk (`[A-Za-z0-9_.-]+`) and 8
    random hex digits, so that two runs of one mission on one router never share keys
    (each would answer the other's tasks)."""
    base = re.sub(r"[^A-Za-z0-9_.-]+", "-", mission.name).strip("-") or "run"
    return f"{base}-{secrets.token_hex(4)}"


def open_bus(config: dict[str, Any], endpoint: str) -> zenoh.Session:
    """The run's zenoh session; a UserError when the router cannot be reached or refuses."""
    import zenoh

    from vehicles_sim.bus.session import open_session

    try:
        return open_session(config)
    except zenoh.ZError as exc:
        raise UserError(f"cannot join the zenoh bus at {endpoint}: {exc}") from None
