"""The training loop of Algorithm 2 over any PettingZoo ParallelEnv with Box/Discrete spaces.

One run: reset, let every agent act (epsilon-greedy on its actor), store the joint transition,
update critic then actor from a sampled mini-batch, soft-update the targets; one CSV row per
episode; a resumable checkpoint every few episodes and at the end. A seeded run is reproducible
to the last digit on one machine: torch and numpy are seeded, torch runs deterministic kernels on
a fixed number of threads, and episode e resets the environment with seed `seed * 100003 + e`.
"""

from __future__ import annotations

import csv
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, cast

import numpy as np
from gymnasium import spaces

from policies.checkpoint import (
    TRAIN_META,
    PolicyMeta,
    load_training,
    save_policy,
    save_training,
)
from policies.env.assignment import Assignment
from policies.maddpg import MADDPG, MADDPGConfig, epsilon
from policies.pipeline import context_dim, expert_steps
from policies.relabel import follower_orders, relabel
from policies.replay import ReplayBuffer, StepBuffer
from policies.torch_state import torch_settings

if TYPE_CHECKING:
    from policies.env.swarm_env import SwarmEnv
    from policies.policy import DecisionSource

LOG_NAME = "episodes.csv"
LOG_FIELDS = ("episode", "steps", "reward", "utility", "epsilon", "update_ms", "critic_loss",
              "actor_loss", "wall_s")

Observations = dict[str, np.ndarray]
Infos = dict[str, dict[str, Any]]
"""PettingZoo's per-agent info dicts: whatever the environment reports."""


class TrainingEnv(Protocol):
    """What the loop uses of a PettingZoo ParallelEnv (pettingzoo ships no types)."""

    @property
    def possible_agents(self) -> Sequence[str]: ...

    @property
    def agents(self) -> Sequence[str]: ...

    def observation_space(self, agent: str) -> spaces.Box: ...

    def action_space(self, agent: str) -> spaces.Discrete: ...

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Observations, Infos]: ...

    def step(self, actions: Mapping[str, int]) -> tuple[
            Observations, dict[str, float], dict[str, bool], dict[str, bool], Infos]: ...


class ProgressQueue(Protocol):
    """Where `run_job` reports finished episodes: a multiprocessing queue, or a stand-in."""

    def put(self, item: tuple[str, EpisodeLog], /) -> None: ...


EnvFactory = Callable[[], TrainingEnv]
"""Builds a fresh ParallelEnv; called once per run (in the run's own process)."""
Expert = Callable[["DecisionSource"], Assignment]
"""env -> the expert's assignment in the env's current decision."""


def _deciding(env: TrainingEnv) -> DecisionSource:
    """`env` as the source of the exact decision state that the pipeline decoder and the
    expert read: only `SwarmEnv` is one, and only it is trained with either."""
    return cast("DecisionSource", env)


def oracle_assignment(env: DecisionSource) -> Assignment:
    """The exact optimum of the env's current decision (`--expert oracle`)."""
    from policies.env.decision import StageTable
    from policies.oracle import solve

    return solve(StageTable.build(env.decision)).assignment


EXPERTS: dict[str, Expert | None] = {"none": None, "oracle": oracle_assignment}
"""`MADDPGConfig.expert` -> how transitions are labelled."""

STEPS_PER_TRANSITION = 4
"""Step-buffer capacity per replay slot: an oracle pipeline averages about 3.5 decoding steps
at N = 9 (one per stage, plus the leader's raw send)."""


@dataclass(frozen=True)
class EpisodeLog:
    episode: int
    steps: int
    reward: float
    """Sum over the episode's steps of the agents' mean reward r_t^n (Eq. 33)."""
    utility: float
    """Mean over steps of `info['utility']` where the environment reports it (Eq. 19), else nan."""
    epsilon: float
    update_ms: float
    """Mean wall time of one update (critic + actor + targets) in this episode."""
    critic_loss: float
    actor_loss: float
    wall_s: float


def episode_seed(seed: int, episode: int) -> int:
    return seed * 100003 + episode


def train(make_env: EnvFactory, config: MADDPGConfig, episodes: int, seed: int, out_dir: Path,
          *, algo: str, resume: bool = False, checkpoint_every: int = 25,
          env_spec: dict[str, Any] | None = None, made_by: str = "", threads: int = 1,
          on_episode: Callable[[EpisodeLog], None] | None = None) -> list[EpisodeLog]:
    """Train for `episodes` episodes in total (a resumed run trains only the missing ones).

    `threads` is torch's intra-op thread count: results are bit-identical only between runs
    with the same count. The run seeds torch and turns deterministic kernels on for its own
    duration; the caller's torch settings and RNG are restored when it returns."""
    if config.expert not in EXPERTS:
        raise ValueError(f"unknown expert {config.expert!r}; known: {', '.join(EXPERTS)}")
    if config.decoder == "pipeline" and config.expert == "none":
        raise ValueError("the pipeline decoder learns from an expert's decoding steps: use "
                         "expert 'oracle', or the 'independent' decoder for pure RL")
    with torch_settings(threads=threads, deterministic=True, seed=seed):
        return _train(make_env, config, episodes, seed, out_dir, algo=algo, resume=resume,
                      checkpoint_every=checkpoint_every, env_spec=env_spec, made_by=made_by,
                      on_episode=on_episode)


def _train(make_env: EnvFactory, config: MADDPGConfig, episodes: int, seed: int, out_dir: Path,
           *, algo: str, resume: bool, checkpoint_every: int, env_spec: dict[str, Any] | None,
           made_by: str, on_episode: Callable[[EpisodeLog], None] | None) -> list[EpisodeLog]:
    env = make_env()
    agents = list(env.possible_agents)
    obs_dim = int(env.observation_space(agents[0]).shape[0])
    n_actions = int(env.action_space(agents[0]).n)
    learner = MADDPG(len(agents), obs_dim, n_actions, config)
    steps = (StepBuffer(STEPS_PER_TRANSITION * config.buffer_size, len(agents),
                        context_dim(len(agents), n_actions), n_actions)
             if learner.pipeline else None)
    replay = ReplayBuffer(config.buffer_size, len(agents), obs_dim, steps)
    rng = np.random.default_rng(seed)
    counters = {"episode": 0, "step": 0}
    out_dir.mkdir(parents=True, exist_ok=True)
    log_path = out_dir / LOG_NAME
    if resume and (out_dir / TRAIN_META).exists():
        counters = load_training(out_dir, learner, replay, rng)
        _truncate_log(log_path, counters["episode"])
    elif log_path.exists():
        log_path.unlink()
    meta = PolicyMeta(algo=algo, config=config, agents=agents, obs_dim=obs_dim,
                      n_actions=n_actions, env=env_spec or {}, made_by=made_by)

    logs: list[EpisodeLog] = []
    with log_path.open("a", newline="") as fh:
        writer = csv.DictWriter(fh, LOG_FIELDS)
        if counters["episode"] == 0:
            writer.writeheader()
        for ep in range(counters["episode"], episodes):
            log = run_episode(env, agents, learner, replay, rng, counters, ep,
                              episode_seed(seed, ep), EXPERTS[config.expert])
            writer.writerow(asdict(log))
            fh.flush()
            logs.append(log)
            counters["episode"] = ep + 1
            if on_episode is not None:
                on_episode(log)
            if (ep + 1) % checkpoint_every == 0 or ep + 1 == episodes:
                save_training(out_dir, learner, replay, counters, rng)
                save_policy(out_dir, learner.actor, meta)
    return logs


def run_episode(env: TrainingEnv, agents: list[str], learner: MADDPG, replay: ReplayBuffer,
                rng: np.random.Generator, counters: dict[str, int], episode: int,
                env_seed: int, expert: Expert | None = None) -> EpisodeLog:
    """One episode of Algorithm 2's inner loops; `counters['step']` counts environment steps.
    With an `expert`, every stored transition also carries its joint action in O_t (the agents
    still act on their own policy: the states are the learner's, the labels the expert's)."""
    cfg = learner.config
    start = time.perf_counter()
    observations, _ = env.reset(seed=env_seed)
    obs = _stack(observations, agents)
    steps, total_reward, utilities = 0, 0.0, []
    update_s, losses = [], []
    eps = epsilon(cfg, counters["step"])
    greedy = learner.greedy(obs, _deciding(env).decision) if learner.pipeline else None
    while env.agents:
        eps = epsilon(cfg, counters["step"])
        if greedy is None:
            actions = learner.act(obs, eps, rng)
        else:
            actions = learner.explore(greedy, eps, rng)
        best = None if expert is None else expert(_deciding(env))
        label = None if best is None else np.array(best.to_actions(len(agents)))
        decoding = ([] if best is None or not learner.pipeline
                    else _expert_steps(_deciding(env), best))
        observations, rewards, terms, truncs, infos = env.step(
            {a: int(actions[i]) for i, a in enumerate(agents)})
        next_obs = _stack(observations, agents, like=obs)
        reward = np.array([rewards.get(a, 0.0) for a in agents], np.float32)
        terminated = any(terms.get(a, False) for a in agents)
        if greedy is not None:
            greedy = learner.greedy(next_obs, _deciding(env).decision) if env.agents else None
        replay.add(obs, actions, reward, next_obs, terminated, label, decoding, greedy)
        obs = next_obs
        steps += 1
        counters["step"] += 1
        total_reward += float(reward.mean())
        info = infos.get(agents[0], {})
        if "utility" in info:
            utilities.append(float(info["utility"]))
        if len(replay) >= cfg.learning_starts and counters["step"] % cfg.update_every == 0:
            t0 = time.perf_counter()
            batch = replay.sample(cfg.batch_size, rng)
            step_batch = replay.sample_steps(cfg.step_batch_size, rng) if learner.pipeline else None
            if step_batch is not None and cfg.relabel > 0:
                orders = follower_orders(rng, len(step_batch.label), len(agents), cfg.relabel)
                step_batch = relabel(step_batch, orders)
            losses.append(learner.update(batch, step_batch))
            update_s.append(time.perf_counter() - t0)
        if all(terms.get(a, False) or truncs.get(a, False) for a in agents):
            break
    return EpisodeLog(
        episode=episode,
        steps=steps,
        reward=total_reward,
        utility=float(np.mean(utilities)) if utilities else float("nan"),
        epsilon=eps,
        update_ms=1e3 * _mean(update_s),
        critic_loss=_mean([x["critic_loss"] for x in losses]),
        actor_loss=_mean([x["actor_loss"] for x in losses]),
        wall_s=time.perf_counter() - start,
    )


def _expert_steps(env: DecisionSource, best: Assignment
                  ) -> list[tuple[np.ndarray, np.ndarray, int, int]]:
    """The expert's decoding steps in the env's current decision, as the step buffer holds them."""
    return [(features, mask, label, step.holder)
            for step, label, features, mask in expert_steps(env.decision, best)]


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else float("nan")


@dataclass(frozen=True)
class EnvSpec:
    """How to build the training environment, as plain data (it goes into policy.json)."""

    n_uavs: int = 9
    model: str = "yolov5s"
    input_size: int = 640
    route: tuple[tuple[float, float, float], ...] | None = None
    """Targets (east_m, north_m, task_gb) in the planner's order, or None for random routes."""

    def make(self) -> SwarmEnv:
        from policies.env import EnvConfig, SwarmEnv
        from policies.system_model import SystemConfig

        config = EnvConfig(system=SystemConfig(n_uavs=self.n_uavs),
                           models=((self.model, self.input_size),))
        return SwarmEnv(config, route=self.route)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EnvSpec:
        route = data.get("route")
        return cls(n_uavs=data["n_uavs"], model=data["model"], input_size=data["input_size"],
                   route=None if route is None else tuple(tuple(t) for t in route))


@dataclass(frozen=True)
class TrainJob:
    """One seeded run, picklable so several can go to worker processes."""

    algo: str
    config: MADDPGConfig
    env: EnvSpec
    episodes: int
    seed: int
    out_dir: Path
    resume: bool = False
    made_by: str = ""
    threads: int = 1


def run_job(job: TrainJob, progress: ProgressQueue | None = None) -> list[EpisodeLog]:
    """Run `job`; each finished episode goes to `progress.put((str(out_dir), log))` if given."""
    def report(log: EpisodeLog) -> None:
        if progress is not None:
            progress.put((str(job.out_dir), log))

    return train(job.env.make, job.config, job.episodes, job.seed, job.out_dir, algo=job.algo,
                 resume=job.resume, env_spec=asdict(job.env), made_by=job.made_by,
                 threads=job.threads, on_episode=report)


def read_log(path: Path) -> list[dict[str, float]]:
    with path.open() as fh:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def _stack(observations: Observations, agents: list[str],
           like: np.ndarray | None = None) -> np.ndarray:
    """(N, obs_dim) in agent order; an agent that has left keeps its last observation."""
    rows = []
    for i, a in enumerate(agents):
        if a in observations:
            rows.append(np.asarray(observations[a], np.float32))
        else:
            assert like is not None
            rows.append(like[i])
    return np.stack(rows)


def _truncate_log(path: Path, episodes: int) -> None:
    """Drop CSV rows written after the checkpoint we resume from (a run killed mid-way)."""
    if not path.exists():
        return
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[: 1 + episodes]))
