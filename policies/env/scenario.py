"""The simulated swarm behind the environment: formation, links, queues, memory, energy, and
the leader's task stream along a route. Pure numpy; `SwarmEnv` wraps it for PettingZoo.

The route as plain data (`RouteTargets`): targets in visiting order as (east_m, north_m,
task_gb), the swarm's home at the ENU origin. The data collected at target q is processed
while the swarm flies on to target q + 1 (Sec. 3.4), one DNN task per synchronisation cycle;
after the last target the swarm flies home and the episode ends.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from policies import system_model as sm
from policies.env.decision import DecisionState, FrameDemand, Outcome, task_blocks
from policies.profile import ModelProfile, load_profile
from policies.system_model import SystemConfig, UtilityWeights

RouteTargets = Sequence[tuple[float, float, float]]
"""Targets in order: (east_m, north_m, task_gb)."""


@dataclass(frozen=True)
class EnvConfig:
    """The environment's scenario; calibrated values are explained in docs/system-model.md."""

    system: SystemConfig = field(default_factory=SystemConfig)
    weights: UtilityWeights = field(default_factory=UtilityWeights)
    models: tuple[tuple[str, int], ...] = (("yolov5s", 640),)
    """The DNN types kappa (model, input size) tasks are drawn from (Table II: 1-3 types)."""
    sync_period_s: float = 0.1
    """One step: the leader issues one task per cycle (calibrated)."""
    task_bytes_per_gb: float = 5000.0
    """Input bytes of one task per GB collected at the target: the cycles to the next target
    are fixed, so more data means bigger tasks. 40 GB gives 200 kB (calibrated)."""
    task_jitter: float = 0.5
    """Each task's data is l_q * task_bytes_per_gb * U(1 - jitter, 1 + jitter)."""
    altitude_m: float = 3000.0
    """The paper's scenario flies at 3 km."""
    formation_radius_m: tuple[float, float] = (100.0, 1500.0)
    """Followers hold fixed offsets around the leader at these distances."""
    leader_load: float = 0.6
    """The leader's own work (sensing, control, the decision) per second of time."""
    follower_load: tuple[float, float] = (0.0, 0.4)
    """Each follower's other work per second, drawn per episode."""
    memory_in_use: tuple[float, float] = (0.6, 0.95)
    """Share of each UAV's memory held by other work, drawn per episode."""
    start_energy: tuple[float, float] = (0.15, 1.0)
    """Battery charge at the start of a random episode (a route episode starts full)."""
    area_m: float = 12000.0
    """Side of the square area random routes are drawn in (the paper: 12 x 12 km)."""
    n_targets: int = 10
    """Targets of a random route (Table II: W in [10, 50])."""
    max_cycles: int = 200
    """Episodes are truncated after this many steps."""


@dataclass
class SwarmState:
    """Mutable state of one episode. Index 0 is the leader."""

    config: EnvConfig
    route: np.ndarray
    """(W, 3): east, north, task_gb."""
    rng: np.random.Generator
    profiles: tuple[ModelProfile, ...]
    offsets: np.ndarray = field(init=False)
    rate_bps: np.ndarray = field(init=False)
    tx_power_w: np.ndarray = field(init=False)
    compute_hz: np.ndarray = field(init=False)
    memory_bytes: np.ndarray = field(init=False)
    memory_in_use: np.ndarray = field(init=False)
    load: np.ndarray = field(init=False)
    battery_j: np.ndarray = field(init=False)
    energy_j: np.ndarray = field(init=False)
    backlog_s: np.ndarray = field(init=False)
    held_bytes: np.ndarray = field(init=False)
    leg: int = 0
    """Index of the target whose data is being processed (flying towards leg + 1)."""
    progress_m: float = 0.0
    cycle: int = 0
    decision: DecisionState = field(init=False)
    kappa: int = 0
    data_bytes: float = 0.0
    frames: tuple[FrameDemand, ...] = field(init=False)

    def __post_init__(self) -> None:
        c, s, rng = self.config, self.config.system, self.rng
        self.frames = tuple(FrameDemand.of(p) for p in self.profiles)
        n = s.n_uavs
        radius = rng.uniform(*c.formation_radius_m, size=n)
        angle = rng.uniform(0.0, 2.0 * np.pi, size=n)
        self.offsets = np.stack([radius * np.cos(angle), radius * np.sin(angle), np.zeros(n)], 1)
        self.offsets[0] = 0.0
        self.tx_power_w = rng.uniform(*s.tx_power_mw, size=n) / 1e3
        bandwidth = rng.uniform(*s.bandwidth_hz, size=n)
        d = sm.distance(self.offsets[:, None, :], self.offsets[None, :, :])
        shadow = rng.normal(0.0, s.shadow_sigma_db, size=(n, n))
        shadow = np.triu(shadow, 1) + np.triu(shadow, 1).T
        loss = sm.ci_path_loss_db(d, s.carrier_hz, s.path_loss_exponent, shadow)
        tx_dbm = 10.0 * np.log10(self.tx_power_w * 1e3)
        ratio = sm.sinr(
            tx_dbm[:, None],
            loss,
            s.interference_mw,
            float(sm.dbm_to_mw(s.noise_dbm)),
            s.sinr_variant,
        )
        self.rate_bps = sm.rate_bps(bandwidth[:, None], ratio)
        self.compute_hz = np.full(n, s.compute_hz)
        self.memory_bytes = rng.uniform(*s.memory_bytes, size=n)
        self.memory_in_use = rng.uniform(*c.memory_in_use, size=n)
        self.load = np.concatenate([[c.leader_load], rng.uniform(*c.follower_load, size=n - 1)])
        self.battery_j = np.full(n, s.battery_j)
        self.energy_j = self.battery_j.copy()
        self.backlog_s = rng.exponential(self.load * c.sync_period_s)
        self.held_bytes = np.zeros(n)

    def randomise_start(self) -> None:
        """Start somewhere along the route with partly drained batteries (training states)."""
        c = self.config
        self.leg = int(self.rng.integers(len(self.route)))
        self.progress_m = float(self.rng.uniform(0.0, self.leg_length()))
        self.energy_j = self.battery_j * self.rng.uniform(*c.start_energy, size=len(self.energy_j))

    def leg_end(self) -> np.ndarray:
        return self.route[self.leg + 1, :2] if self.leg + 1 < len(self.route) else np.zeros(2)

    def leg_length(self) -> float:
        east, north = self.leg_end() - self.route[self.leg, :2]
        return math.hypot(east, north)

    def positions(self) -> np.ndarray:
        """(N, 3) ENU positions: the leader on its leg, the followers at their offsets."""
        if self.leg >= len(self.route):  # the route is flown: the swarm is home
            return np.array([0.0, 0.0, self.config.altitude_m])[None, :] + self.offsets
        start = self.route[self.leg, :2]
        length = self.leg_length()
        along = (self.leg_end() - start) * (self.progress_m / length if length > 0 else 0.0)
        leader = np.array([*(start + along), self.config.altitude_m])
        return leader[None, :] + self.offsets

    def new_task(self) -> None:
        """Issue the cycle's task and freeze the decision state it is made in."""
        c, s, rng = self.config, self.config.system, self.rng
        self.kappa = int(rng.integers(len(self.profiles)))
        self.data_bytes = (
            max(float(self.route[self.leg, 2]), 0.5)
            * c.task_bytes_per_gb
            * (rng.uniform(1.0 - c.task_jitter, 1.0 + c.task_jitter))
        )
        cycles_per_bit = rng.uniform(*s.cycles_per_bit)
        fly_j = sm.flight_energy(sm.propulsion_power(s.speed_mps), c.sync_period_s)
        home = sm.distance(self.positions()[:, :2], np.zeros(2))
        free = self.memory_bytes * (1.0 - self.memory_in_use) - self.held_bytes
        self.decision = DecisionState(
            task=task_blocks(self.frames[self.kappa], self.data_bytes, s, cycles_per_bit),
            deadline_s=float(rng.uniform(*s.deadline_s)),
            compute_hz=self.compute_hz,
            backlog_s=self.backlog_s.copy(),
            free_memory_bytes=np.maximum(free, 0.0),
            energy_left_j=self.energy_j - fly_j,
            return_energy_j=sm.return_energy(home, s.speed_mps),
            battery_j=self.battery_j,
            rate_bps=self.rate_bps,
            tx_power_w=self.tx_power_w,
            energy_efficiency=s.energy_efficiency,
            weights=c.weights,
        )

    def advance(self, outcome: Outcome) -> bool:
        """Apply the decision's outcome and fly one cycle on; True once the route is done."""
        c, s = self.config, self.config.system
        dt = c.sync_period_s
        self.energy_j = self.decision.energy_left_j - outcome.energy_j
        queued = self.backlog_s + outcome.busy_s
        self.backlog_s = np.maximum(queued - dt, 0.0)
        # Memory of a stage is held until the queue ahead of and including it has drained.
        drained = np.divide(self.backlog_s, queued, out=np.zeros_like(queued), where=queued > 0)
        self.held_bytes = (self.held_bytes + outcome.memory_bytes) * drained
        self.backlog_s += self.rng.exponential(self.load * dt)
        self.cycle += 1
        self.progress_m += s.speed_mps * dt
        while self.progress_m >= self.leg_length():
            self.progress_m -= self.leg_length()
            self.leg += 1
            if self.leg >= len(self.route):
                return True
        return False


def random_route(rng: np.random.Generator, config: EnvConfig) -> np.ndarray:
    """W targets uniform over the area around home, task sizes uniform over Table II's."""
    half = config.area_m / 2.0
    xy = rng.uniform(-half, half, size=(config.n_targets, 2))
    gb = rng.uniform(*config.system.task_gb, size=(config.n_targets, 1))
    return np.concatenate([xy, gb], axis=1)


def load_profiles(config: EnvConfig) -> tuple[ModelProfile, ...]:
    return tuple(load_profile(model, size) for model, size in config.models)
