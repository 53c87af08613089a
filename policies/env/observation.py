"""The agents' observation (the paper's Eq. 32), scaled to O(1).

One function builds it from the swarm's state, so the environment and the live swarm
(`swarmctl.dnn.tasks`) cannot drift apart. The paper's observation holds the task (l_t,
kappa_t, l_completed, tau_t), every UAV's energy and memory, and the positions. What the
oracle's decision also depends on, and the paper's list leaves out, is added so that a
policy of the observation can in principle match it:

- per UAV queue backlog (t_await, Eq. 9), over 200 ms and over this task's tau_t (C7 compares
  it with tau_t);
- per UAV return energy e^rendez over the battery (C5: energy left must cover it);
- per UAV transmission power over Table II's maximum (e_trans, Eq. 15);
- per UAV time to compute the whole task, cycles / f_n, over tau_t (t_comp, Eq. 11, and C7);
- per UAV the share of the task's cycles it can compute before tau_t, (tau_t - backlog) /
  (cycles / f_n), and the share of the task's memory that fits, free memory / memory of all
  blocks: C7 and C3 as a fraction of the task, which a cut (a fixed fraction of the model for
  one model) is compared with directly, instead of a quotient the network has to learn;
- per pair (u, v) the time to send the raw input over the link, W_0 / r_uv, over tau_t
  (t_trans, Eq. 10: every cut's size is a fixed multiple of W_0 for a model, so this one
  matrix gives every link's share of C7). The rate r_uv folds in bandwidth, shadowing and
  distance (Eqs. 3-5), none of which the positions alone reveal.
Ratios are clipped at `RATIO_CAP` (beyond it, C7 or C3 is out of reach, or sure, anyway).
"""

from __future__ import annotations

import numpy as np

from policies.env.scenario import SwarmState

RATIO_CAP = 5.0
"""Largest value a time-over-deadline feature takes."""


def observation_dim(n_uavs: int) -> int:
    """Length of one agent's observation for a swarm of `n_uavs`."""
    return 6 + 13 * n_uavs + n_uavs * n_uavs


def observe(swarm: SwarmState, l_completed: int) -> np.ndarray:
    """(N, observation_dim(N)) float32: row i is agent `uav_i`'s observation of the decision
    `swarm.decision` about to be made; `l_completed` is the previous task's (0 at the start).

    Layout: l_t, kappa_t, l_completed, tau_t; per UAV energy left, free memory, backlog;
    positions relative to the leader (3N); the next target relative to the leader (2); then
    the additions of the module docstring: backlog / tau_t, return energy, transmission
    power, compute time / tau_t, compute share before tau_t, memory share (N each), raw-input
    link times / tau_t (N x N, row = sender);
    last the agent's one-hot index (N).
    """
    c, s, d = swarm.config, swarm.config.system, swarm.decision
    n = s.n_uavs
    n_blocks = max(len(p.blocks) for p in swarm.profiles)
    pos = swarm.positions()
    radius = c.formation_radius_m[1]
    tau = d.deadline_s
    rate = np.where(np.eye(n, dtype=bool), np.inf, d.rate_bps)
    link_s = d.task.cut_bits[0] / rate
    compute_s = d.task.cum_cycles[-1] / d.compute_hz
    shared = np.concatenate(
        [
            [
                swarm.data_bytes / (c.task_bytes_per_gb * s.task_gb[1]),
                swarm.kappa / max(len(swarm.profiles) - 1, 1),
                l_completed / n_blocks,
                tau / s.deadline_s[1],
            ],
            d.energy_left_j / d.battery_j,
            d.free_memory_bytes / s.memory_bytes[1],
            d.backlog_s / s.deadline_s[1],
            ((pos - pos[0]) / radius).ravel(),
            (swarm.leg_end() - pos[0, :2]) / c.area_m,
            np.minimum(d.backlog_s / tau, RATIO_CAP),
            d.return_energy_j / d.battery_j,
            d.tx_power_w / (s.tx_power_mw[1] / 1e3),
            np.minimum(compute_s / tau, RATIO_CAP),
            np.clip((tau - d.backlog_s) / compute_s, -RATIO_CAP, RATIO_CAP),
            np.minimum(d.free_memory_bytes / d.task.cum_memory[-1], RATIO_CAP),
            np.minimum(link_s / tau, RATIO_CAP).ravel(),
        ]
    ).astype(np.float32)
    return np.concatenate([np.broadcast_to(shared, (n, len(shared))),
                           np.eye(n, dtype=np.float32)], axis=1)


def relabelled_columns(order: np.ndarray) -> np.ndarray:
    """(..., observation_dim(N)) int: the columns that turn an observation row into the same
    row of the swarm relabelled so that its UAV i is UAV `order[..., i]` here (the layout of
    `observe`; the leader stays 0). For relabelling followers, which are exchangeable: the
    environment draws each one's place, links and load the same way (`SwarmState`)."""
    n = order.shape[-1]
    per_uav = [order + start for start in (4, 4 + n, 4 + 2 * n)]
    positions = (4 + 3 * n + 3 * order[..., :, None] + np.arange(3)).reshape(*order.shape[:-1], -1)
    base = 6 + 6 * n
    ratios = [order + base + k * n for k in range(6)]
    links = base + 6 * n + (order[..., :, None] * n + order[..., None, :]).reshape(
        *order.shape[:-1], -1)
    fixed = np.broadcast_to(np.arange(4), (*order.shape[:-1], 4))
    target = np.broadcast_to(4 + 6 * n + np.arange(2), (*order.shape[:-1], 2))
    return np.concatenate([fixed, *per_uav, positions, target, *ratios, links,
                           base + 6 * n + n * n + order], axis=-1)
