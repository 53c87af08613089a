"""The vehicle's parameters (PARAM_* protocol): ArduCopter's names, units and meanings.

Each name is the ArduCopter parameter that does what the simulated vehicle does, in
ArduCopter's units (cm, cm/s, mAh), so a ground station's parameter screens and a user's
ArduPilot habits carry over; the model reads them through `Params.si` in SI units. Where a
default differs from ArduCopter's (a failsafe that is on, a larger battery) the spec says why.
Ranges are the ones the simulation honours, which may be narrower than ArduCopter's:
a value the vehicle would not act on is refused, not stored.

`save`/`load` are the parameter storage (MAV_CMD_PREFLIGHT_STORAGE), in the "NAME VALUE"
text format MAVProxy's `param save` writes and `param load` reads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from vehicles_sim.energy import MEAN_PACK_V


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: default, allowed range, the factor to SI units, and what it means."""

    name: str
    default: float
    low: float
    high: float
    doc: str
    to_si: float = 1.0

    @property
    def default_si(self) -> float:
        return self.default * self.to_si


CM = 0.01
MAH_TO_WH = MEAN_PACK_V / 1000.0
"""A mAh of this pack's charge is worth this many Wh (at the mean voltage of its discharge)."""

FENCE_ALT_MAX_BIT = 1
FENCE_CIRCLE_BIT = 2
FENCE_POLYGON_BIT = 4
AUTO_ALLOW_ARMING = 1
AUTO_TAKEOFF_WITHOUT_THROTTLE = 2
"""AUTO_OPTIONS bits 0 and 1, as ArduCopter numbers them."""

PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("WPNAV_SPEED", 1000.0, 50.0, 3000.0,
              "horizontal speed nu between waypoints, cm/s", CM),
    ParamSpec("WPNAV_SPEED_UP", 250.0, 10.0, 1000.0, "climb rate limit, cm/s", CM),
    ParamSpec("WPNAV_SPEED_DN", 150.0, 10.0, 1000.0, "descent rate limit, cm/s", CM),
    ParamSpec("WPNAV_RADIUS", 200.0, 0.0, 10000.0,
              "waypoint acceptance radius when an item gives none, cm", CM),
    ParamSpec("PILOT_TKOFF_ALT", 1000.0, 100.0, 50000.0,
              "takeoff altitude when a takeoff command gives none, cm (ArduCopter's default "
              "0 leaves it to the stick, which the simulation has not)", CM),
    ParamSpec("RTL_ALT", 1500.0, 0.0, 300000.0,
              "altitude to climb to before returning home, cm", CM),
    ParamSpec("BATT_CAPACITY", 6500.0, 1.0, 1_000_000.0,
              f"battery capacity, mAh (about 100 Wh at the pack's mean {MEAN_PACK_V:g} V)"),
    ParamSpec("BATT_LOW_MAH", 1300.0, 0.0, 1_000_000.0,
              "low-battery failsafe when the charge left falls to this, mAh, 0 = off "
              "(20 % of the default pack: ArduCopter ships it off)"),
    ParamSpec("BATT_FS_LOW_ACT", 2.0, 0.0, 2.0,
              "what the low-battery failsafe does: 0 = warn only, 1 = land, 2 = RTL"),
    ParamSpec("FS_GCS_ENABLE", 0.0, 0.0, 1.0,
              "ground-station failsafe: 1 = RTL when GCS heartbeats stop, 0 = off"),
    ParamSpec("FS_GCS_TIMEOUT", 5.0, 0.1, 600.0,
              "GCS failsafe timeout, s of wall-clock time without a GCS heartbeat"),
    ParamSpec("FENCE_ENABLE", 0.0, 0.0, 1.0, "geofence on (1) or off (0)"),
    ParamSpec("FENCE_TYPE", 7.0, 0.0, 7.0,
              "fences on: 1 = maximum altitude, 2 = circle around home, 4 = polygons and "
              "circles uploaded as a fence mission (a bitmask)"),
    ParamSpec("FENCE_ACTION", 1.0, 0.0, 1.0,
              "on a breach: 1 = RTL (LAND when more than 100 m past the fence), "
              "0 = report only"),
    ParamSpec("FENCE_ALT_MAX", 100.0, 10.0, 1000.0, "maximum altitude above home, m"),
    ParamSpec("FENCE_RADIUS", 300.0, 30.0, 10000.0, "circular fence radius around home, m"),
    ParamSpec("FENCE_MARGIN", 2.0, 1.0, 10.0,
              "margin a polygon fence keeps, m: pre-arm refuses one larger than an inclusion "
              "circle's radius (ArduCopter's avoidance use is not modelled)"),
    ParamSpec("ARMING_CHECK", 1.0, 0.0, 1048575.0,
              "pre-arm checks (battery above its failsafe, inside the fence): 0 = none, "
              "any other value = all (ArduCopter's bitmask, collapsed to all or none)"),
    ParamSpec("AUTO_OPTIONS", 0.0, 0.0, 3.0,
              "1 = may arm in AUTO, 2 = an AUTO mission takes off without the pilot's "
              "throttle (which the simulation has not): with 0, a GCS starts a mission "
              "with MAV_CMD_MISSION_START"),
)

SPECS_BY_NAME = {spec.name: spec for spec in PARAM_SPECS}


def battery_params(wh: float) -> dict[str, float]:
    """BATT_CAPACITY for a pack of `wh`, with BATT_LOW_MAH at the default's share of it (the
    level is in mAh, so a bigger pack with the default level would keep a smaller reserve)."""
    capacity = round(wh / MAH_TO_WH)
    share = SPECS_BY_NAME["BATT_LOW_MAH"].default / SPECS_BY_NAME["BATT_CAPACITY"].default
    return {"BATT_CAPACITY": capacity, "BATT_LOW_MAH": round(capacity * share)}


def battery_pct(mah: float, capacity_mah: float) -> float:
    """`mah` (BATT_LOW_MAH, say) as a % of the pack (0 for 0: a level that is off)."""
    return min(100.0, 100.0 * mah / capacity_mah) if capacity_mah > 0 else 0.0


class Params:
    """Current parameter values, in PARAM_SPECS order (the PARAM_VALUE index)."""

    def __init__(self, overrides: dict[str, float] | None = None):
        self.reset()
        for name, value in (overrides or {}).items():
            if not self.set(name, value):
                raise ValueError(f"bad parameter {name}={value}")

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def __len__(self) -> int:
        return len(PARAM_SPECS)

    def si(self, name: str) -> float:
        """`name` in SI units (m, m/s) for the model."""
        return self._values[name] * SPECS_BY_NAME[name].to_si

    def names(self) -> list[str]:
        return [spec.name for spec in PARAM_SPECS]

    def index(self, name: str) -> int:
        return self.names().index(name)

    def set(self, name: str, value: float) -> bool:
        """Set `name` if it exists and `value` is in range; return whether it was set."""
        spec = SPECS_BY_NAME.get(name)
        if spec is None or not (math.isfinite(value) and spec.low <= value <= spec.high):
            return False
        self._values[name] = float(value)
        return True

    def reset(self) -> None:
        """Every parameter back to its default (MAV_CMD_PREFLIGHT_STORAGE param1 = 2)."""
        self._values = {spec.name: spec.default for spec in PARAM_SPECS}

    def save(self, path: Path) -> None:
        """Write every value, one "NAME VALUE" line each, replacing `path` atomically."""
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text("".join(f"{name} {value:.9g}\n" for name, value in self._values.items()))
        tmp.replace(path)

    def load(self, path: Path) -> list[str]:
        """Take the values in `path` (unknown names and bad values are skipped, as ArduPilot
        skips them); the lines skipped, for a warning."""
        skipped = []
        for raw in path.read_text().splitlines():
            line = raw.split("#", 1)[0].strip()
            if not line:
                continue
            fields = line.replace(",", " ").split()
            try:
                ok = len(fields) == 2 and self.set(fields[0], float(fields[1]))
            except ValueError:
                ok = False
            if not ok:
                skipped.append(raw)
        return skipped
