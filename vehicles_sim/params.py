"""The vehicle's parameters (PARAM_* protocol): failsafe thresholds and flight limits.

Names follow ArduPilot's where the meaning matches, but units are SI throughout and stated
here, so the names ending in a unit differ from ArduPilot's centimetre ones on purpose.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: default, allowed range and what it means."""

    name: str
    default: float
    low: float
    high: float
    doc: str


PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("WP_SPEED", 10.0, 0.5, 30.0, "horizontal speed nu between waypoints, m/s"),
    ParamSpec("WP_SPEED_UP", 2.5, 0.1, 10.0, "climb rate limit, m/s"),
    ParamSpec("WP_SPEED_DN", 1.5, 0.1, 10.0, "descent rate limit, m/s"),
    ParamSpec("WP_RADIUS", 2.0, 0.0, 100.0, "default waypoint acceptance radius, m"),
    ParamSpec("TKOFF_ALT", 10.0, 1.0, 500.0, "takeoff altitude when a command gives none, m"),
    ParamSpec("RTL_ALT_M", 15.0, 0.0, 500.0, "altitude to climb to before returning home, m"),
    ParamSpec("BATT_CAP_WH", 100.0, 0.01, 10000.0, "battery capacity, Wh"),
    ParamSpec("FS_BATT_PCT", 20.0, 0.0, 99.0, "RTL when remaining charge falls to this %, 0 = off"),
    ParamSpec("FS_GCS_TIMEOUT", 0.0, 0.0, 600.0,
              "RTL after this many wall-clock seconds without a GCS heartbeat, 0 = off"),
    ParamSpec("FENCE_RADIUS", 0.0, 0.0, 100000.0, "RTL beyond this distance from home, m, 0 = off"),
    ParamSpec("ARMING_CHECK", 1.0, 0.0, 1048575.0,
              "pre-arm checks (battery above its failsafe, inside the fence): 0 = none, "
              "any other value = all (ArduCopter's bitmask, collapsed to all or none)"),
)

SPECS_BY_NAME = {spec.name: spec for spec in PARAM_SPECS}


class Params:
    """Current parameter values, in PARAM_SPECS order (the PARAM_VALUE index)."""

    def __init__(self, overrides: dict[str, float] | None = None):
        self._values = {spec.name: spec.default for spec in PARAM_SPECS}
        for name, value in (overrides or {}).items():
            if not self.set(name, value):
                raise ValueError(f"bad parameter {name}={value}")

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def __len__(self) -> int:
        return len(PARAM_SPECS)

    def names(self) -> list[str]:
        return [spec.name for spec in PARAM_SPECS]

    def index(self, name: str) -> int:
        return self.names().index(name)

    def set(self, name: str, value: float) -> bool:
        """Set `name` if it exists and `value` is in range; return whether it was set."""
        spec = SPECS_BY_NAME.get(name)
        if spec is None or not spec.low <= value <= spec.high:
            return False
        self._values[name] = float(value)
        return True
