"""Checkpoints as safetensors plus JSON, never pickle: a policy to run, or a training to resume.

A *policy* directory holds `policy.safetensors` (the actor's weights) and `policy.json` (the
config, the agent order, the spaces and how it was made); `load_policy` turns it into a `Policy`.
A *training* checkpoint adds `training.safetensors` (critic, targets, Adam moments, the replay
buffer, torch's RNG state) and `training.json` (counters, numpy's RNG state, Adam's hyper-
parameters), so a resumed run continues exactly where it stopped.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.numpy import load_file as load_numpy
from safetensors.numpy import save_file as save_numpy
from safetensors.torch import load_file, save_file

from policies.actors import make_actor
from policies.maddpg import MADDPG, MADDPGConfig, actor_input_dim
from policies.policy import DecisionSource
from policies.replay import ReplayBuffer
from policies.runtime import ActorPolicy

PRETRAINED_DIR = Path(__file__).parent / "pretrained"
"""Shipped policies, one sub-directory per method (`gdm-maddpg`, `maddpg`, `maddpg-pp`)."""
DEFAULT_POLICY = "gdm-maddpg"
"""What `--policy default` names."""

POLICY_WEIGHTS, POLICY_META = "policy.safetensors", "policy.json"
TRAIN_TENSORS, TRAIN_REPLAY = "training.safetensors", "replay.safetensors"
TRAIN_META = "training.json"


@dataclass
class PolicyMeta:
    """What `policy.json` records besides the weights."""

    algo: str
    config: MADDPGConfig
    agents: list[str]
    obs_dim: int
    n_actions: int
    env: dict[str, Any] = field(default_factory=dict)
    """The environment settings the policy was trained on (model, N, route source ...)."""
    made_by: str = ""
    """The command that produced it."""

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=1)

    @classmethod
    def from_json(cls, text: str) -> PolicyMeta:
        data = json.loads(text)
        data["config"] = MADDPGConfig(**data["config"])
        return cls(**data)


def resolve_policy_dir(name: str | Path) -> Path:
    """`default` and the method names map to `policies/pretrained/<name>`; else a directory."""
    text = str(name)
    if text == "default":
        text = DEFAULT_POLICY
    shipped = PRETRAINED_DIR / text
    if "/" not in text and (shipped / POLICY_META).exists():
        return shipped
    return Path(name)


def save_policy(directory: Path, actor: torch.nn.Module, meta: PolicyMeta) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    save_file({k: v.contiguous() for k, v in actor.state_dict().items()},
              str(directory / POLICY_WEIGHTS))
    (directory / POLICY_META).write_text(meta.to_json() + "\n")


def read_policy_meta(name: str | Path) -> PolicyMeta:
    directory = resolve_policy_dir(name)
    path = directory / POLICY_META
    if not path.exists():
        raise FileNotFoundError(f"no policy in {directory} (expected {POLICY_META})")
    return PolicyMeta.from_json(path.read_text())


def build_actor(meta: PolicyMeta) -> torch.nn.Module:
    """The untrained network `meta` describes (load its weights next)."""
    cfg = meta.config
    return make_actor(cfg.actor, actor_input_dim(cfg, len(meta.agents), meta.obs_dim,
                                                 meta.n_actions),
                      meta.n_actions, hidden=cfg.hidden, steps=cfg.diffusion_steps)


def load_policy(name: str | Path = "default", env: DecisionSource | None = None) -> ActorPolicy:
    """The policy in a directory (or `default`, a shipped one) as a ready `Policy`; `env`
    (whose `.decision` it reads) is needed by the pipeline decoder."""
    meta = read_policy_meta(name)
    actor = build_actor(meta)
    actor.load_state_dict(load_file(str(resolve_policy_dir(name) / POLICY_WEIGHTS)))
    return ActorPolicy(actor, meta.agents, meta.config.decoder, env)


def save_training(directory: Path, learner: MADDPG, replay: ReplayBuffer,
                  counters: dict[str, int], np_rng: np.random.Generator) -> None:
    """Everything a resumed run needs; written atomically enough (tmp file, then rename)."""
    directory.mkdir(parents=True, exist_ok=True)
    tensors: dict[str, torch.Tensor] = {"rng.torch": torch.get_rng_state()}
    for name, module in learner.modules().items():
        tensors.update({f"{name}.{k}": v.contiguous() for k, v in module.state_dict().items()})
    groups = {}
    for name, opt in learner.optimizers().items():
        state = opt.state_dict()
        for idx, slots in state["state"].items():
            tensors.update({f"{name}.{idx}.{k}": v for k, v in slots.items()})
        groups[name] = state["param_groups"]
    _atomic(directory / TRAIN_TENSORS, lambda p: save_file(tensors, str(p)))
    _atomic(directory / TRAIN_REPLAY, lambda p: save_numpy(replay.arrays(), str(p)))
    meta = {"counters": counters, "replay_cursor": replay.cursor, "replay_count": replay.count,
            "steps_cursor": replay.steps.cursor if replay.steps is not None else 0,
            "param_groups": groups,
            "np_rng": np_rng.bit_generator.state}
    _atomic(directory / TRAIN_META, lambda p: p.write_text(json.dumps(meta)))


def load_training(directory: Path, learner: MADDPG, replay: ReplayBuffer,
                  np_rng: np.random.Generator) -> dict[str, int]:
    """Restore what `save_training` wrote into fresh objects; returns the counters."""
    meta = json.loads((directory / TRAIN_META).read_text())
    tensors = load_file(str(directory / TRAIN_TENSORS))
    torch.set_rng_state(tensors["rng.torch"])
    for name, module in learner.modules().items():
        prefix = f"{name}."
        module.load_state_dict({k[len(prefix):]: v for k, v in tensors.items()
                                if k.startswith(prefix)})
    for name, opt in learner.optimizers().items():
        state: dict[int, dict[str, torch.Tensor]] = {}
        for key, value in tensors.items():
            head, _, rest = key.partition(".")
            if head == name:
                idx, _, slot = rest.partition(".")
                state.setdefault(int(idx), {})[slot] = value
        opt.load_state_dict({"state": state, "param_groups": meta["param_groups"][name]})
    replay.restore(load_numpy(str(directory / TRAIN_REPLAY)), meta["replay_cursor"],
                   meta["replay_count"], meta["steps_cursor"])
    np_rng.bit_generator.state = meta["np_rng"]
    return meta["counters"]


def _atomic(path: Path, write: Callable[[Path], object]) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    write(tmp)
    tmp.replace(path)
