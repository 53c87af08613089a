"""The paper's random scenario (Section 7, Table II): W targets in a square, tasks in [0, 80] GB."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

AREA_M = 12_000.0
"""Side of the square inspection area, centred on the origin."""
TASK_GB = (0.0, 80.0)
"""L_q range of Table II."""


@dataclass(frozen=True)
class Instance:
    east_north_m: np.ndarray
    task_gb: np.ndarray


def paper_instance(targets: int, seed: int) -> Instance:
    """W targets uniform in the 12 km square around the origin, rounded to 0.1 m and 0.1 GB.

    Rounded so that a mission file written from it holds exactly the same instance.
    """
    rng = np.random.default_rng(seed)
    half = AREA_M / 2
    xy = np.round(rng.uniform(-half, half, size=(targets, 2)), 1)
    task = np.round(rng.uniform(*TASK_GB, size=targets), 1)
    return Instance(xy, task)
