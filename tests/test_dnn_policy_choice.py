"""Which policy `swarmctl run` decides with: the shipped GDM-MADDPG trained for the swarm's N
and DNN, else a shipped any-swarm policy at every N from 2 to 64; the decoder without weights
(saying why) only when none is installed; a checkpoint for another swarm refused with both
shapes."""

from __future__ import annotations

import pytest

from policies.env import EnvConfig, SwarmEnv
from policies.system_model import SystemConfig
from swarmctl.dnn import setup as dnn_run
from swarmctl.dnn.setup import make_policy
from swarmctl.errors import UserError


def env_for(n_uavs: int, model: str, size: int) -> SwarmEnv:
    env = SwarmEnv(EnvConfig(system=SystemConfig(n_uavs=n_uavs), models=((model, size),)))
    env.reset(seed=0)
    return env


def test_auto_takes_the_paper_policy_for_the_paper_swarm() -> None:
    choice = make_policy("auto", env_for(9, "yolov5s", 640))
    policy = choice.policy
    assert (choice.name, choice.not_learned) == ("gdm-maddpg", None)
    env = env_for(9, "yolov5s", 640)
    obs, _ = env.reset(seed=3)
    actions = policy.act(obs)
    assert set(actions) == set(env.agents)
    assert all(0 <= int(a) <= env.action_space(agent).n - 1 for agent, a in actions.items())


def test_auto_takes_the_any_swarm_policy_where_no_policy_was_trained_for_the_swarm() -> None:
    env = env_for(3, "alexnet", 224)
    choice = make_policy("auto", env)
    assert (choice.name, choice.not_learned) == ("gdm-set", None)
    observations, _ = env.reset(seed=2)
    assert set(choice.policy.act(observations)) == set(env.agents)


@pytest.mark.parametrize("n_uavs", [13, 20, 64])
def test_beyond_the_exact_teachers_sizes_auto_takes_the_pure_rl_any_swarm_policy(
        n_uavs: int) -> None:
    env = env_for(n_uavs, "yolov5s", 640)
    choice = make_policy("auto", env)
    assert (choice.name, choice.not_learned) == ("mlp-set-rl", None)
    observations, _ = env.reset(seed=5)
    actions = choice.policy.act(observations)
    assert set(actions) == set(env.agents)
    assert all(0 <= int(a) <= env.action_space(agent).n - 1 for agent, a in actions.items())


def test_without_any_learned_policy_auto_says_why_it_decides_without_weights(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(dnn_run, "ANY_SWARM_POLICY", "no-such-policy")
    monkeypatch.setattr(dnn_run, "LARGE_SWARM_POLICY", "no-such-policy-either")
    choice = make_policy("auto", env_for(3, "alexnet", 224))
    assert choice.name == "decoder-only"
    assert choice.not_learned is not None
    assert "N=3, alexnet@224" in choice.not_learned and "N=9 yolov5s@640" in choice.not_learned
    assert "no-such-policy-either" in choice.not_learned


def test_a_baseline_asked_for_by_name_is_reported_as_not_learned() -> None:
    assert make_policy("greedy", env_for(9, "yolov5s", 640)).not_learned == (
        "--policy greedy is a baseline")


def test_a_checkpoint_for_another_swarm_is_refused_naming_both() -> None:
    with pytest.raises(UserError, match=r"trained for N=9, yolov5s@640.*N=3, yolov5s@640"):
        make_policy("default", env_for(3, "yolov5s", 640))


def test_two_runs_of_one_mission_get_bus_names_of_their_own() -> None:
    """Issue 17, case 6: the run name was the mission name alone, so two runs of one
    mission on one router answered each other's tasks."""
    from swarmctl.dnn.session import run_name
    from tests.dnn_helpers import demo_mission

    names = {run_name(demo_mission()) for _ in range(20)}
    assert len(names) == 20
    assert all(name.startswith("demo-") for name in names)
