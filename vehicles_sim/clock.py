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
