"""A run's outcome in one word, with the exit code `swarmctl run` ends with.

The summary line, `report.json` and the exit code are all read off this one value, so they
cannot disagree. A mission succeeded only when every vehicle completed its mission and the
leader reached every target; anything less is a failure a script must see.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, TypedDict

Result = Literal["success", "mission_failed", "preflight_refused", "interrupted"]

EXIT_CODES: Mapping[Result, int] = {
    "success": 0,
    "mission_failed": 1,
    # 2 is a user error (a bad file or flag), raised before anything flies.
    "preflight_refused": 3,
    "interrupted": 130,  # Ctrl-C or SIGTERM, as a shell reports SIGINT
}

HELD = "held on the ground: another vehicle failed preflight"
"""The reason of a vehicle that passed preflight but was held with the rest."""


class VehicleStatus(TypedDict):
    """What the outcome reads of a report's `vehicles` row."""

    status: str
    reason: str | None


class TargetReach(TypedDict):
    """What the outcome reads of a report's `targets` row."""

    id: str
    reached_s: float | None


class OutcomeDict(TypedDict):
    """`RunOutcome` in report.json."""

    result: Result
    exit_code: int
    reasons: list[str]


@dataclass(frozen=True)
class RunOutcome:
    result: Result
    reasons: tuple[str, ...]
    """One line per thing that kept the run from succeeding (empty on success)."""

    @property
    def exit_code(self) -> int:
        return EXIT_CODES[self.result]

    def to_dict(self) -> OutcomeDict:
        return {"result": self.result, "exit_code": self.exit_code,
                "reasons": list(self.reasons)}


def outcome(vehicles: Mapping[str, VehicleStatus], targets: Sequence[TargetReach],
            interrupted: bool) -> RunOutcome:
    """From the report's `vehicles` (status, reason) and `targets` (reached_s) rows."""
    failed = {sysid: row for sysid, row in vehicles.items() if row["status"] != "completed"}
    if any(row["status"] == "preflight" for row in failed.values()) and not interrupted:
        # The vehicles held only because another failed are no reason of their own.
        failed = {s: r for s, r in failed.items() if r.get("reason") != HELD}
        return RunOutcome("preflight_refused", _lines(failed))
    lines = _lines(failed)
    missed = [t["id"] for t in targets if t["reached_s"] is None]
    if missed:
        lines += (f"{len(missed)} of {len(targets)} targets not reached: "
                  + ", ".join(missed[:10]) + (" ..." if len(missed) > 10 else ""),)
    if interrupted:
        return RunOutcome("interrupted", lines)
    return RunOutcome("mission_failed" if lines else "success", lines)


def _lines(rows: Mapping[str, VehicleStatus]) -> tuple[str, ...]:
    return tuple(f"vehicle {sysid}: {row['status']}"
                 + (f" ({row['reason']})" if row.get("reason") else "")
                 for sysid, row in rows.items())
