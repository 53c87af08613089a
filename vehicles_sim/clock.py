"""Simulated time running `speedup` times faster than the wall clock.

Flight, energy and time_boot_ms follow simulated time; link timeouts (mission re-requests,
lost ground-station heartbeats) follow wall time, because the client on the other end of the
link runs in wall time.
"""

from __future__ import annotations

import time
from collections.abc import Callable

MIN_SPEEDUP = 1.0
MAX_SPEEDUP = 200.0


class SimClock:
    """Maps wall time to simulated seconds since boot: sim = (wall - wall_at_boot) * speedup."""

    def __init__(self, speedup: float = 1.0, wall: Callable[[], float] = time.monotonic):
        if not MIN_SPEEDUP <= speedup <= MAX_SPEEDUP:
            raise ValueError(
                f"speedup must be in [{MIN_SPEEDUP:g}, {MAX_SPEEDUP:g}], got {speedup}"
            )
        self.speedup = float(speedup)
        self._wall = wall
        self._boot_wall = wall()

    def wall(self) -> float:
        """Wall-clock seconds (monotonic) of the source this clock reads."""
        return self._wall()

    def sim_at(self, wall: float) -> float:
        """Simulated seconds since boot at wall time `wall`."""
        return (wall - self._boot_wall) * self.speedup

    def now(self) -> float:
        """Simulated seconds since boot now."""
        return self.sim_at(self._wall())


def time_boot_ms(sim_s: float) -> int:
    """MAVLink time_boot_ms (uint32, wraps after 49.7 days of simulated time)."""
    return int(sim_s * 1000.0) & 0xFFFFFFFF


def seconds_until(utc_s: float, hour: float, minute: float, second: float) -> float:
    """Seconds from Unix time `utc_s` to the next UTC time of day hour:minute:second (-1: not
    given), as ArduPilot's AP_RTC::get_time_utc counts them for NAV_DELAY: the largest field
    given sets the period (a day, an hour, a minute); nothing given is no wait. A -1 below a
    given field counts as 0 (ArduPilot's arithmetic would take it as -1)."""
    fields = (hour, minute, second)
    given = [i for i, value in enumerate(fields) if value != -1.0]
    if not given:
        return 0.0
    period = (86_400.0, 3_600.0, 60.0)[given[0]]
    target = sum(max(value, 0.0) * unit for value, unit in zip(fields, (3_600.0, 60.0, 1.0),
                                                                   strict=True))
    return (target - utc_s) % period
