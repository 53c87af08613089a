"""Which policy `swarmctl run` decides with: the shipped GDM-MADDPG trained for the swarm's N
and DNN, greedy otherwise, and a checkpoint for another swarm refused with both shapes."""

from __future__ import annotations

import pytest

from policies.env import EnvConfig, SwarmEnv
from policies.system_model import SystemConfig
from swarmctl.dnn_run import make_policy
from swarmctl.errors import UserError


def env_for(n_uavs: int, model: str, size: int) -> SwarmEnv:
    env = SwarmEnv(EnvConfig(system=SystemConfig(n_uavs=n_uavs), models=((model, size),)))
    env.reset(seed=0)
    return env


def test_auto_takes_the_paper_policy_for_the_paper_swarm() -> None:
    policy, name = make_policy("auto", env_for(9, "yolov5s", 640))
    assert name == "gdm-maddpg"
    env = env_for(9, "yolov5s", 640)
    obs, _ = env.reset(seed=3)
    actions = policy.act(obs)
    assert set(actions) == set(env.agents)
    assert all(0 <= int(a) <= env.action_space(agent).n - 1 for agent, a in actions.items())


def test_auto_falls_back_to_greedy_when_nothing_was_trained_for_the_swarm() -> None:
    assert make_policy("auto", env_for(3, "alexnet", 224))[1] == "greedy"


def test_a_checkpoint_for_another_swarm_is_refused_naming_both() -> None:
    with pytest.raises(UserError, match=r"trained for N=9, yolov5s@640.*N=3, yolov5s@640"):
        make_policy("default", env_for(3, "yolov5s", 640))
