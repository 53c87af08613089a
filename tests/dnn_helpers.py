"""Shared pieces of the DNN-stage tests: the demo mission, target events, a checkpoint."""

from __future__ import annotations

from pathlib import Path

from swarmctl.flight.controller import TargetReached
from swarmctl.mission.files import Mission, load_mission

DEMO = Path(__file__).parent.parent / "missions" / "demo.yaml"


def demo_mission() -> Mission:
    return load_mission(DEMO)


def reached(mission: Mission, target: str) -> TargetReached:
    """The event the controller sends when the leader reaches `target`."""
    gb = next(t.task_gb for t in mission.targets if t.id == target)
    return TargetReached(target, gb, seq=0, sim_s=0.0, wall_s=0.0, positions={})


def write_checkpoint(directory: Path, n_uavs: int, obs_dim: int, n_actions: int,
                     seed: int = 0) -> Path:
    """A small MLP actor saved as `policies.checkpoint` saves a trained one."""
    import torch

    from policies.actors import make_actor
    from policies.checkpoint import PolicyMeta, save_policy
    from policies.maddpg import MADDPGConfig

    torch.manual_seed(seed)
    config = MADDPGConfig(actor="mlp", hidden=16)
    actor = make_actor("mlp", obs_dim + n_uavs, n_actions, hidden=16)
    save_policy(directory, actor, PolicyMeta("maddpg", config, [f"uav_{i}" for i in range(n_uavs)],
                                             obs_dim, n_actions, made_by="tests"))
    return directory
