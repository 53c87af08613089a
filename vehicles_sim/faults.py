"""Seeded packet loss and delay on a vehicle's link, each direction on its own.

Used by tests to show the mission protocol completes over a lossy link; off by default.
"""

from __future__ import annotations

import random
from dataclasses import dataclass


@dataclass(frozen=True)
class FaultSpec:
    """Fractions of datagrams dropped (0..1) and a delay with uniform jitter, seconds."""

    drop_in: float = 0.0
    drop_out: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("drop_in", "drop_out"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be within [0, 1]")
        if self.delay_s < 0 or self.jitter_s < 0:
            raise ValueError("delay_s and jitter_s must not be negative")


class Faults:
    """Decides each datagram's fate: None (dropped) or the delay before it is handled."""

    def __init__(self, spec: FaultSpec, stream: int = 0):
        self.spec = spec
        self._rng = random.Random(spec.seed * 1_000_003 + stream)

    def inbound(self) -> float | None:
        return self._fate(self.spec.drop_in)

    def outbound(self) -> float | None:
        return self._fate(self.spec.drop_out)

    def _fate(self, drop: float) -> float | None:
        if drop > 0 and self._rng.random() < drop:
            return None
        jitter = self._rng.uniform(0.0, self.spec.jitter_s) if self.spec.jitter_s else 0.0
        return self.spec.delay_s + jitter
