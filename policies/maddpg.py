"""MADDPG with a diffusion (GDM-MADDPG) or MLP actor: the learner of Algorithm 2.

Centralised training, decentralised execution. The critic of agent n sees every agent's
observation and the other agents' actions, and outputs one value per discrete action of agent n:
Q_n(O, a_-n, .) in R^A, so Q_n(O, A) is the entry at a_n. Scoring all of an agent's choices at
once is what makes the actor's objective, E_{a_n ~ softmax(x_0)} Q_n(O, a_-n, a_n), exact and
differentiable for discrete actions (no Gumbel relaxation). The N critics share one network
(3 x 256, Section 7.1) with the agent's one-hot index as input. The actor is shared too
(parameter sharing): its input is the agent's own observation plus the same one-hot, so one
network learns every agent's role from N times the data. Target copies follow by soft updates.

Two decoders turn the actor's scores into a joint action (`MADDPGConfig.decoder`):
`independent`, every agent's arg-max over its own cuts (Algorithm 2 as written), and
`pipeline` (`policies.pipeline`), the agents deciding in the order the data reaches them.
What a trained actor needs to decide (`ActorPolicy`, `decide`) is `policies.runtime`.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor, nn
from torch.nn import functional as F

from policies.actors import ActorKind, DiffusionActor, make_actor
from policies.diffusion import Diffusion
from policies.env.decision import DecisionState
from policies.pipeline import context_dim
from policies.replay import Batch, StepBatch
from policies.runtime import Decoder, decide, pipeline_inputs, with_agent_ids


@dataclass
class MADDPGConfig:
    """Hyper-parameters; defaults are the paper's (Section 7.1) where it gives them."""

    actor: ActorKind = "diffusion"
    """'diffusion' = GDM-MADDPG (reverse chain as the actor); 'mlp' = plain MADDPG."""
    diffusion_steps: int = 5
    """T, the number of denoising steps of the diffusion actor."""
    hidden: int = 256
    """Width of the actor's two hidden layers and the critic's three (Section 7.1)."""
    lr_actor: float = 1e-3
    """Adam learning rate of the actor (Section 7.1: 1e-3)."""
    lr_critic: float = 1e-3
    """Adam learning rate of the critic (Section 7.1: 1e-3)."""
    batch_size: int = 512
    """Mini-batch b sampled from the buffer per update (Section 7.1: 512)."""
    gamma: float = 0.9
    """Discount factor gamma_m (Section 7.1: 0.9)."""
    tau: float = 0.01
    """Soft-update rate of the target networks: theta' <- tau theta + (1 - tau) theta'."""
    eps0: float = 0.9
    """Initial exploration probability epsilon_0 (Section 7.1: 0.9)."""
    eps_decay: float = 3e-4
    """beta: epsilon_k = max(eps_min, eps0 * exp(-beta * k)) after k environment steps. The
    paper's 1e-4 would leave epsilon at 0.18 after the default run's 16 000 steps; 3e-4
    brings it to 0.05 by step 10 000, so the last third of the budget exploits."""
    eps_min: float = 0.02
    """Floor of the exploration probability."""
    buffer_size: int = 100_000
    """Capacity of the replay ring buffer, in joint transitions."""
    learning_starts: int = 512
    """Environment steps collected before the first update."""
    update_every: int = 10
    """Environment steps between two updates (the paper does not say; 10 fits the 15-minute
    CPU budget: a diffusion update at b = 512 costs ~100-300 ms on one core)."""
    entropy_weight: float = 0.2
    """alpha: the actor maximises E_pi[Q] / std(Q) + alpha H(pi); keeps softmax(x_0) from
    saturating on a wrong action before the critic is right (its gradient would vanish)."""
    denoise_weight: float = 0.5
    """Weight of Eq. 31's denoising loss on the batch's good actions (diffusion actor), and,
    with an expert, of the MLP actor's cross-entropy on the expert's actions."""
    denoise_quantile: float = 0.8
    """Without an expert: transitions whose reward is above this quantile of the batch count as
    'good' for Eq. 31 (the paper's pure RL)."""
    expert: str = "none"
    """'none': pure RL (the paper's Algorithm 2). 'oracle': the paper's Section 8 suggestion,
    an expert from exhaustive search: the oracle's joint action is stored with every
    transition and is the 'good action' of Eq. 31 (diffusion) or of a cross-entropy term
    (MLP, so the comparison stays fair); the critic's -Q term is kept."""
    grad_clip: float = 10.0
    """Max gradient norm of actor and critic updates."""
    decoder: Decoder = "independent"
    """'independent': each agent's arg-max over its cuts from its observation alone (Algorithm
    2 on any env). 'pipeline': the agents decide in pipeline order with the holder's context
    and masked constraints (`policies.pipeline`, `SwarmEnv` only); it needs an expert, whose
    decoding steps are the labels. `swarmctl train --expert oracle` picks it."""
    step_batch_size: int = 256
    """Pipeline decoder: expert decoding steps per actor update (N actor rows each, so 256
    steps cost the actor what 2 304 agent rows do)."""
    q_weight: float = 0.1
    """Pipeline decoder: weight of the critic's -Q term against the imitation of the expert's
    steps (cross-entropy through the actor, plus Eq. 31 for the diffusion actor)."""
    relabel: float = 1.0
    """Pipeline decoder: share of each update's expert steps seen in a swarm with its
    followers renumbered at random (`policies.relabel`): exact extra data at no oracle cost.
    0 trains on the steps as stored (the fourth round's shipped runs)."""


def default_decoder(expert: str) -> Decoder:
    """The decoder a run uses unless told otherwise: the pipeline needs an expert's steps."""
    return "independent" if expert == "none" else "pipeline"


def epsilon(config: MADDPGConfig, step: int) -> float:
    """Exploration probability after `step` environment steps (Section 7.1)."""
    return max(config.eps_min, config.eps0 * math.exp(-config.eps_decay * step))


class CentralCritic(nn.Module):
    """Q_n(O, a_-n, .): all observations, the other agents' one-hot actions and n's one-hot
    index in; agent n's A action values out. obs (B, N, D), actions (B, N, A), agent (B,)."""

    def __init__(self, n_agents: int, obs_dim: int, n_actions: int, hidden: int = 256):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(n_agents * (obs_dim + n_actions + 1), hidden), nn.ReLU(),
            nn.Linear(hidden, hidden), nn.ReLU(),
            nn.Linear(hidden, hidden), nn.ReLU(),
            nn.Linear(hidden, n_actions),
        )

    def forward(self, obs: Tensor, actions: Tensor, agent: Tensor) -> Tensor:
        own = F.one_hot(agent, obs.shape[1]).to(obs.dtype)
        others = actions * (1.0 - own)[:, :, None]
        return self.net(torch.cat([obs.flatten(1), others.flatten(1), own], dim=1))


class MADDPG:
    """Actor, critic, their targets and optimisers, and one update step of Algorithm 2."""

    def __init__(self, n_agents: int, obs_dim: int, n_actions: int, config: MADDPGConfig):
        self.n_agents, self.obs_dim, self.n_actions = n_agents, obs_dim, n_actions
        self.config = config
        self.pipeline = config.decoder == "pipeline"
        self.actor = make_actor(config.actor, actor_input_dim(config, n_agents, obs_dim, n_actions),
                                n_actions, hidden=config.hidden, steps=config.diffusion_steps)
        self.critic = CentralCritic(n_agents, obs_dim, n_actions, config.hidden)
        # The pipeline decoder's critic target is the greedy action recorded at the next
        # state, so it has no target actor to keep.
        self.target_actor = (None if self.pipeline
                             else copy.deepcopy(self.actor).requires_grad_(False))
        self.target_critic = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=config.lr_actor)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=config.lr_critic)

    @torch.no_grad()
    def act(self, obs: np.ndarray, explore_eps: float, rng: np.random.Generator,
            state: DecisionState | None = None) -> np.ndarray:
        """Every agent's action for one step; obs (N, obs_dim). Epsilon-greedy per agent.
        The pipeline decoder also reads the decision `state` (the stage terms)."""
        return self.explore(self.greedy(obs, state), explore_eps, rng)

    def greedy(self, obs: np.ndarray, state: DecisionState | None = None) -> np.ndarray:
        """The joint action the actor picks, without exploration."""
        return decide(self.actor, self.config.decoder, obs, state)

    def explore(self, greedy: np.ndarray, explore_eps: float,
                rng: np.random.Generator) -> np.ndarray:
        """Epsilon-greedy per agent around `greedy`."""
        explore = rng.random(self.n_agents) < explore_eps
        random_actions = rng.integers(0, self.n_actions, size=self.n_agents)
        return np.where(explore, random_actions, greedy)

    def update(self, batch: Batch, steps: StepBatch | None = None) -> dict[str, float]:
        """Critic regression to the target value, then the actor ascends Q (Algorithm 2).

        The critic and actor are shared, so each sampled transition trains them for one agent
        n drawn at random: an unbiased estimate of the sum over agents at 1/N of the cost.
        The pipeline decoder's actor learns from `steps` (expert decoding steps) instead.
        """
        cfg = self.config
        obs = torch.as_tensor(batch.obs)
        next_obs = torch.as_tensor(batch.next_obs)
        taken = torch.as_tensor(batch.actions)
        actions = F.one_hot(taken, self.n_actions).float()
        rows = torch.arange(obs.shape[0])
        agent = torch.randint(0, self.n_agents, (obs.shape[0],))
        reward = torch.as_tensor(batch.rewards)[rows, agent]
        not_done = 1.0 - torch.as_tensor(batch.dones)

        with torch.no_grad():
            if self.target_actor is None:  # decoding needs the next state's stage terms
                next_taken = torch.as_tensor(batch.next_actions).clamp(min=0)
            else:
                next_taken = self.target_actor(with_agent_ids(next_obs).flatten(0, 1)).argmax(-1)
                next_taken = next_taken.view_as(taken)
            next_actions = F.one_hot(next_taken, self.n_actions).float()
            next_q = self.target_critic(next_obs, next_actions, agent)
            next_q = next_q.gather(1, next_taken[rows, agent][:, None]).squeeze(1)
            target = reward + cfg.gamma * not_done * next_q
        q_all = self.critic(obs, actions, agent)
        q = q_all.gather(1, taken[rows, agent][:, None]).squeeze(1)
        critic_loss = F.mse_loss(q, target)
        self.critic_opt.zero_grad()
        critic_loss.backward()
        nn.utils.clip_grad_norm_(self.critic.parameters(), cfg.grad_clip)
        self.critic_opt.step()

        if self.pipeline:
            actor_loss, denoise_loss = self._pipeline_actor_step(steps)
        else:
            actor_loss, denoise_loss = self._independent_actor_step(obs, actions, agent, reward,
                                                                   q_all, batch)
        soft_update(self.target_critic, self.critic, cfg.tau)
        if self.target_actor is not None:
            soft_update(self.target_actor, self.actor, cfg.tau)
        return {"critic_loss": critic_loss.item(), "actor_loss": actor_loss.item(),
                "denoise_loss": denoise_loss.item()}

    def _independent_actor_step(self, obs: Tensor, actions: Tensor, agent: Tensor,
                                reward: Tensor, q_all: Tensor, batch: Batch
                                ) -> tuple[Tensor, Tensor]:
        """Algorithm 2's actor step for agent n: ascend E_{softmax(x_0)} Q_n, plus Eq. 31."""
        cfg = self.config
        rows = torch.arange(obs.shape[0])
        actor_obs = with_agent_ids(obs)[rows, agent]
        log_probs = F.log_softmax(self.actor(actor_obs), dim=-1)
        probs = log_probs.exp()
        q_all = q_all.detach()
        expected_q = (probs * q_all).sum(-1).mean() / (q_all.std() + 1e-6)
        entropy = -(probs * log_probs).sum(-1).mean()
        actor_loss = -expected_q - cfg.entropy_weight * entropy
        denoise_loss = self._denoise_loss(actor_obs, actions[rows, agent], reward, batch)
        self.actor_opt.zero_grad()
        (actor_loss + cfg.denoise_weight * denoise_loss).backward()
        nn.utils.clip_grad_norm_(self.actor.parameters(), cfg.grad_clip)
        self.actor_opt.step()
        return actor_loss, denoise_loss

    def _pipeline_actor_step(self, steps: StepBatch | None) -> tuple[Tensor, Tensor]:
        """The pipeline actor on expert steps: cross-entropy of the expert's move over the
        masked (v, b) grid, through the whole reverse chain for the diffusion actor, plus
        Eq. 31 on the move as x_0 (+1 at the move, -1 elsewhere), minus q_weight times the
        holder's E_{b ~ pi} Q_holder(O, a_-holder, b), pi being the grid's marginal over b."""
        cfg = self.config
        if steps is None:
            zero = torch.zeros(())
            return zero, zero
        obs = torch.as_tensor(steps.obs)
        inputs = pipeline_inputs(with_agent_ids(obs), torch.as_tensor(steps.features))
        batch, n, _ = inputs.shape
        mask = torch.as_tensor(steps.mask)
        label = torch.as_tensor(steps.label)
        holder = torch.as_tensor(steps.holder)
        scores = self.actor(inputs.flatten(0, 1)).view(batch, n, -1)
        grid = scores.masked_fill(~mask, -1e9).flatten(1)
        imitation = F.cross_entropy(grid, label)
        with torch.no_grad():
            taken = F.one_hot(torch.as_tensor(steps.actions), self.n_actions).float()
            q_all = self.critic(obs, taken, holder)
        marginal = grid.softmax(-1).view(batch, n, -1).sum(1)
        expected_q = (marginal * q_all).sum(-1).mean() / (q_all.std() + 1e-6)
        actor_loss = imitation - cfg.q_weight * expected_q
        denoise_loss = torch.zeros(())
        if cfg.actor == "diffusion" and cfg.denoise_weight > 0:
            x_0 = 2.0 * F.one_hot(label, n * self.n_actions).float().view(batch * n, -1) - 1.0
            denoise_loss = self._diffusion().denoising_loss(x_0, inputs.flatten(0, 1))
        self.actor_opt.zero_grad()
        (actor_loss + cfg.denoise_weight * denoise_loss).backward()
        nn.utils.clip_grad_norm_(self.actor.parameters(), cfg.grad_clip)
        self.actor_opt.step()
        return actor_loss, denoise_loss

    def _denoise_loss(self, actor_obs: Tensor, actions: Tensor, rewards: Tensor,
                      batch: Batch) -> Tensor:
        """The imitation term: Eq. 31 on good actions, x_0 = 2 one_hot(a) - 1.

        Pure RL: good = the batch's actions with a reward above a quantile (diffusion only).
        Expert: good = the expert's action of every agent in every labelled transition; the
        MLP actor gets the cross-entropy of its scores on it instead (no Eq. 31 to apply).
        """
        cfg = self.config
        if cfg.denoise_weight <= 0:
            return torch.zeros(())
        if cfg.expert == "none":
            if cfg.actor != "diffusion":
                return torch.zeros(())
            good = rewards >= torch.quantile(rewards, cfg.denoise_quantile)
            return self._diffusion().denoising_loss(2.0 * actions[good] - 1.0, actor_obs[good])
        expert = torch.as_tensor(batch.expert).flatten()
        labelled = expert >= 0
        if not bool(labelled.any()):
            return torch.zeros(())
        obs = with_agent_ids(torch.as_tensor(batch.obs)).flatten(0, 1)[labelled]
        expert = expert[labelled]
        if cfg.actor == "mlp":
            return F.cross_entropy(self.actor(obs), expert)
        x_0 = 2.0 * F.one_hot(expert, self.n_actions).float() - 1.0
        return self._diffusion().denoising_loss(x_0, obs)

    def _diffusion(self) -> Diffusion:
        """The diffusion model of the actor (only called where `config.actor` is one)."""
        assert isinstance(self.actor, DiffusionActor)
        return self.actor.diffusion

    def modules(self) -> dict[str, nn.Module]:
        out = {"actor": self.actor, "critic": self.critic, "target_critic": self.target_critic}
        if self.target_actor is not None:
            out["target_actor"] = self.target_actor
        return out

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {"actor_opt": self.actor_opt, "critic_opt": self.critic_opt}


@torch.no_grad()
def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    for t, s in zip(target.parameters(), source.parameters(), strict=True):
        t.lerp_(s, tau)


def actor_input_dim(config: MADDPGConfig, n_agents: int, obs_dim: int, n_actions: int) -> int:
    """The actor's input: observation, agent one-hot and, pipeline decoder, the step context."""
    extra = context_dim(n_agents, n_actions) if config.decoder == "pipeline" else 0
    return obs_dim + n_agents + extra
