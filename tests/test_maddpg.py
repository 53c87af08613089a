"""MADDPG's parts: the centralised critic, exploration, the replay ring, and learning a game."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from torch.nn import functional as F

from policies.maddpg import MADDPG, CentralCritic, MADDPGConfig, epsilon
from policies.replay import Batch, ReplayBuffer
from policies.runtime import with_agent_ids

sys.path.insert(0, str(Path(__file__).parent))
from toy_marl_env import MatchingGame  # noqa: E402


def test_epsilon_decays_from_eps0_at_beta() -> None:
    cfg = MADDPGConfig(eps_decay=1e-4)
    assert epsilon(cfg, 0) == 0.9
    assert epsilon(cfg, 10_000) == 0.9 * math.exp(-1.0)
    assert epsilon(cfg, 10**7) == cfg.eps_min


def test_critic_of_agent_n_ignores_n_s_own_action_but_not_the_others() -> None:
    torch.manual_seed(0)
    critic = CentralCritic(n_agents=3, obs_dim=2, n_actions=4)
    obs = torch.randn(1, 3, 2)
    base = F.one_hot(torch.tensor([[0, 1, 2]]), 4).float()
    own_changed = F.one_hot(torch.tensor([[3, 1, 2]]), 4).float()
    other_changed = F.one_hot(torch.tensor([[0, 3, 2]]), 4).float()
    agent0 = torch.tensor([0])
    q = critic(obs, base, agent0)
    assert q.shape == (1, 4)
    assert torch.equal(q, critic(obs, own_changed, agent0))
    assert not torch.equal(q, critic(obs, other_changed, agent0))


def test_agent_ids_are_appended_per_agent() -> None:
    out = with_agent_ids(torch.zeros(5, 3, 2))
    assert out.shape == (5, 3, 5)
    assert torch.equal(out[2, 1, 2:], torch.tensor([0.0, 1.0, 0.0]))


def test_replay_ring_overwrites_the_oldest_and_samples_what_it_holds() -> None:
    buf = ReplayBuffer(capacity=3, n_agents=2, obs_dim=1)
    for i in range(5):
        buf.add(np.full((2, 1), i), np.array([i, i]), np.zeros(2), np.zeros((2, 1)), False)
    assert len(buf) == 3 and buf.cursor == 2
    assert sorted(buf.obs[:, 0, 0].tolist()) == [2.0, 3.0, 4.0]
    batch = buf.sample(50, np.random.default_rng(0))
    assert set(batch.actions[:, 0].tolist()) == {2, 3, 4}


def _learn_matching_game(actor: str, updates: int) -> float:
    """Train on the one-step matching game and return the greedy policy's success rate."""
    torch.manual_seed(0)
    env = MatchingGame(n_agents=2, n_actions=3, horizon=1)
    cfg = MADDPGConfig(actor=actor, batch_size=64, hidden=64, gamma=0.0)
    learner = MADDPG(2, 3, 3, cfg)
    buf = ReplayBuffer(2000, 2, 3)
    rng = np.random.default_rng(0)
    agents = env.possible_agents
    for ep in range(updates):
        obs, _ = env.reset(seed=ep)
        o = np.stack([obs[a] for a in agents])
        a = learner.act(o, 1.0, rng)
        _, rewards, _, _, _ = env.step({ag: int(a[i]) for i, ag in enumerate(agents)})
        buf.add(o, a, np.array([rewards[ag] for ag in agents]), o, True)
        if len(buf) >= 64:
            learner.update(buf.sample(64, rng))
    right = 0
    for k in range(3):
        acts = learner.act(np.eye(3, dtype=np.float32)[[k, k]], 0.0, rng)
        right += int(acts.tolist() == [k, (k + 1) % 3])
    return right / 3


@pytest.mark.slow
def test_mlp_maddpg_solves_the_matching_game() -> None:
    assert _learn_matching_game("mlp", 400) == 1.0


@pytest.mark.slow
def test_gdm_maddpg_solves_the_matching_game() -> None:
    assert _learn_matching_game("diffusion", 800) == 1.0


def _batch_with_expert(expert: np.ndarray, n_agents: int = 2, obs_dim: int = 3) -> Batch:
    rng = np.random.default_rng(1)
    b = len(expert)
    return Batch(obs=rng.normal(size=(b, n_agents, obs_dim)).astype(np.float32),
                 actions=np.zeros((b, n_agents), np.int64),
                 rewards=rng.normal(size=(b, n_agents)).astype(np.float32),
                 next_obs=np.zeros((b, n_agents, obs_dim), np.float32),
                 dones=np.ones(b, np.float32), expert=expert,
                 next_actions=np.full((b, n_agents), -1, np.int64))


@pytest.mark.parametrize("actor", ["mlp", "diffusion"])
def test_expert_term_is_zero_without_an_expert_or_without_labels(actor: str) -> None:
    torch.manual_seed(0)
    labels = np.array([[1, 2], [0, 1]])
    none = MADDPG(2, 3, 3, MADDPGConfig(actor=actor, hidden=16, expert="none"))
    oracle = MADDPG(2, 3, 3, MADDPGConfig(actor=actor, hidden=16, expert="oracle"))
    batch = _batch_with_expert(labels)
    obs, acts = torch.zeros(2, 5), torch.zeros(2, 3)
    rewards = torch.tensor([1.0, 1.0])
    if actor == "mlp":  # pure RL: the MLP has no Eq. 29 term at all
        assert none._denoise_loss(obs, acts, rewards, batch).item() == 0.0
    unlabelled = _batch_with_expert(np.full((2, 2), -1))
    assert oracle._denoise_loss(obs, acts, rewards, unlabelled).item() == 0.0
    assert oracle._denoise_loss(obs, acts, rewards, batch).item() > 0.0


def test_mlp_expert_term_is_the_cross_entropy_on_every_agents_label() -> None:
    torch.manual_seed(0)
    learner = MADDPG(2, 3, 3, MADDPGConfig(actor="mlp", hidden=16, expert="oracle"))
    labels = np.array([[1, -1], [0, 2]])  # one agent unlabelled: it is left out
    batch = _batch_with_expert(labels)
    scores = learner.actor(with_agent_ids(torch.as_tensor(batch.obs)))
    want = (F.cross_entropy(scores[0, 0:1], torch.tensor([1])) * 1
            + F.cross_entropy(scores[1], torch.tensor([0, 2])) * 2) / 3
    got = learner._denoise_loss(torch.zeros(2, 5), torch.zeros(2, 3), torch.ones(2), batch)
    assert got.item() == pytest.approx(want.item(), rel=1e-6)


def test_replay_keeps_the_expert_label_and_minus_one_without() -> None:
    buf = ReplayBuffer(capacity=4, n_agents=2, obs_dim=1)
    buf.add(np.zeros((2, 1)), np.array([0, 0]), np.zeros(2), np.zeros((2, 1)), False,
            np.array([3, 0]))
    buf.add(np.zeros((2, 1)), np.array([0, 0]), np.zeros(2), np.zeros((2, 1)), False)
    assert buf.expert[:2].tolist() == [[3, 0], [-1, -1]]
    assert "expert" in buf.arrays()
