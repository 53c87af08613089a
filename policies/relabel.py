"""Follower relabelling: more expert steps for the pipeline actor without more oracle calls.

The environment draws every follower the same way (place in the formation, link, memory,
load, power), so renumbering the followers of a state gives another state of the same
distribution, and the oracle's answer in it is the same pipeline with its UAVs renumbered (U
does not depend on the numbers). The actor, though, reads the swarm as a vector in UAV order
and its own row by a one-hot index: without help it has to learn each follower's slot of that
vector separately, from the few states where that follower mattered. A relabelled copy of an
expert step costs a gather, where an oracle label is most of a rollout's cost. The policy
trained without it generalised worse than it fitted, which is what more data of the same
kind addresses (the measurements: docs/learning.md, "Choices, and why").
"""

from __future__ import annotations

import numpy as np

from policies.env.observation import relabelled_columns
from policies.pipeline import relabelled_feature_columns
from policies.replay import StepBatch


def follower_orders(rng: np.random.Generator, batch: int, n_uavs: int, share: float
                    ) -> np.ndarray:
    """(batch, N) int: a uniformly random order of the followers for a `share` of the rows,
    the identity for the rest; the leader stays 0."""
    keys = rng.random((batch, n_uavs - 1))
    keep = rng.random(batch) >= share
    keys[keep] = np.arange(n_uavs - 1)  # argsort of increasing keys: the identity
    return np.concatenate([np.zeros((batch, 1), np.int64), 1 + np.argsort(keys, axis=1)], 1)


def relabel(steps: StepBatch, order: np.ndarray) -> StepBatch:
    """The steps as seen in the relabelled swarms: UAV i of row k is UAV `order[k, i]` of the
    stored step. Agent rows are gathered, UAV-indexed columns permuted, and the expert's move
    (v, b) and the holder renamed to v's and the holder's new numbers."""
    batch, n = order.shape
    rows = np.arange(batch)[:, None]
    inverse = np.argsort(order, axis=1)
    n_cuts = steps.mask.shape[2]
    agents = order[:, :, None]
    obs = steps.obs[rows[:, :, None], agents, relabelled_columns(order)[:, None, :]]
    features = steps.features[rows[:, :, None], agents,
                              relabelled_feature_columns(order, n_cuts)[:, None, :]]
    v, b = np.divmod(steps.label, n_cuts)
    label = inverse[np.arange(batch), v] * n_cuts + b
    holder = inverse[np.arange(batch), steps.holder]
    return StepBatch(obs, steps.actions[rows, order], features, steps.mask[rows, order],
                     label, holder)
