"""The diffusion actor: schedule values, reverse-chain shapes, gradients through all T steps."""

from __future__ import annotations

import copy
import math

import pytest
import torch

from policies.diffusion import Diffusion, timestep_embedding, vp_schedule


def test_vp_schedule_matches_hand_values_for_t2() -> None:
    s = vp_schedule(2)
    # alpha_t = exp(-0.1/2 - 0.5 * 9.9 * (2t - 1) / 4)
    a1, a2 = math.exp(-0.05 - 9.9 / 8), math.exp(-0.05 - 3 * 9.9 / 8)
    assert s.alphas.tolist() == pytest.approx([a1, a2], rel=1e-6)
    assert s.betas.tolist() == pytest.approx([1 - a1, 1 - a2], rel=1e-6)
    assert s.alpha_bars.tolist() == pytest.approx([a1, a1 * a2], rel=1e-6)


@pytest.mark.parametrize("steps", [1, 2, 5, 10])
def test_alpha_bar_T_is_pure_noise_whatever_T(steps: int) -> None:
    assert float(vp_schedule(steps).alpha_bars[-1]) == pytest.approx(math.exp(-5.05), rel=1e-5)


def test_timestep_embedding_is_sin_then_cos() -> None:
    emb = timestep_embedding(torch.tensor([0, 3]), 4)
    assert emb.shape == (2, 4)
    assert emb[0].tolist() == [0.0, 0.0, 1.0, 1.0]
    assert emb[1, 0].item() == pytest.approx(math.sin(3.0))
    assert emb[1, 1].item() == pytest.approx(math.sin(3.0 / 100.0))


def test_reverse_step_is_eq_28_with_a_known_noise_prediction() -> None:
    """One step (T = 1) with eps_theta forced to a constant gives Eq. 28 exactly."""
    torch.manual_seed(0)
    d = Diffusion(obs_dim=3, action_dim=2, steps=1)
    for p in d.eps_net.net[-1].parameters():
        torch.nn.init.zeros_(p)
    d.eps_net.net[-1].bias.data[:] = torch.tensor([0.5, -1.0])
    x_T = torch.tensor([[1.0, 2.0]])
    beta, alpha, abar = d.betas[0], d.alphas[0], d.alpha_bars[0]
    want = (x_T - beta / torch.sqrt(1 - abar) * torch.tensor([0.5, -1.0])) / torch.sqrt(alpha)
    assert torch.allclose(d.sample(torch.zeros(1, 3), x_T=x_T), want)


def test_critic_gradient_reaches_every_layer_through_the_chain() -> None:
    torch.manual_seed(0)
    d = Diffusion(obs_dim=4, action_dim=6, steps=5)
    x0 = d.sample(torch.randn(8, 4))
    assert x0.shape == (8, 6)
    (-x0[:, 2].sum()).backward()  # stands in for -Q
    grads = [p.grad for p in d.eps_net.parameters()]
    assert all(g is not None and g.abs().sum() > 0 for g in grads)


def test_denoising_loss_falls_when_the_network_learns_the_noise() -> None:
    """Eq. 29 trained on one fixed x_0 per observation: the eps-prediction error shrinks."""
    torch.manual_seed(0)
    d = Diffusion(obs_dim=2, action_dim=3, steps=5, hidden=64)
    obs = torch.eye(2).repeat(64, 1)
    first_cut, second_cut = torch.tensor([1.0, -1.0, -1.0]), torch.tensor([-1.0, 1.0, -1.0])
    x_0 = torch.where(obs[:, :1] > 0, first_cut, second_cut)
    opt = torch.optim.Adam(d.parameters(), lr=3e-3)
    first = d.denoising_loss(x_0, obs).item()
    for _ in range(300):
        loss = d.denoising_loss(x_0, obs)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert first > 0.5
    assert d.denoising_loss(x_0, obs).item() < 0.5 * first


def test_a_decision_after_a_weight_update_uses_the_new_weights() -> None:
    """Decisions keep the chain's step shares between calls; no write may leave them stale:
    an optimiser step on the step MLP, then `load_state_dict` of another model's weights."""
    torch.manual_seed(0)
    d, other = Diffusion(obs_dim=4, action_dim=3, steps=5), Diffusion(obs_dim=4, action_dim=3)
    obs = torch.randn(6, 4)

    def decide(model: Diffusion) -> torch.Tensor:
        with torch.no_grad():
            return model.eval().sample(obs, stochastic=False)

    before = decide(d)
    assert torch.equal(decide(d), before)  # the second call runs on the kept chain
    opt = torch.optim.SGD(d.eps_net.t_mlp.parameters(), lr=0.5)
    d.train()
    d.sample(obs).sum().backward()
    opt.step()
    updated = decide(d)
    assert not torch.equal(updated, before)
    fresh = Diffusion(obs_dim=4, action_dim=3)
    fresh.load_state_dict(d.state_dict())
    assert torch.equal(decide(fresh), updated)
    d.load_state_dict(other.state_dict())
    assert torch.equal(decide(d), decide(other))


def _float64_chain(d: Diffusion, obs: torch.Tensor) -> torch.Tensor:
    """The chain from x_T = 0 on the same float32 weights, evaluated in float64."""
    wide = copy.deepcopy(d).double()
    zero = torch.zeros(obs.shape[0], d.action_dim, dtype=torch.float64)
    return wide.sample(obs.double(), x_T=zero, stochastic=False)


def _chain_tolerance(d: Diffusion, reference: torch.Tensor) -> float:
    """How far a float32 evaluation of the chain may be from its float64 value, whatever
    the CPU, kernel or thread count. Rounding errors of random sign add up like a random walk
    (Higham, Accuracy and Stability of Numerical Algorithms, section 2.8): about sqrt(n) unit
    roundoffs at the scale of the terms for a sum of n terms. A step's widest path is two
    products of width `hidden`, sqrt(2 hidden) roundoffs; T steps, sqrt(T); the scale is the
    chain's largest output (at least 1); and a factor 4 of headroom. Against float64 the
    float32 chains measured 7-29 roundoffs on two CPUs at one and two threads; this allows
    90 (T = 1) to 290 (T = 10), and a wrong fold is off by more than 0.1."""
    hidden = d.eps_net.net[2].in_features
    unit = torch.finfo(torch.float32).eps / 2
    scale = max(1.0, float(reference.abs().max()))
    return 4.0 * math.sqrt(2 * hidden) * math.sqrt(d.steps) * unit * scale


@pytest.mark.parametrize("steps", [1, 2, 5, 10])
def test_the_noise_free_chain_is_the_chain_from_zero_and_follows_a_replaced_layer(
        steps: int) -> None:
    """The noise-free chain folds each step's coefficients into the last layer: it is the
    chain run from an explicit zero x_T up to float32 rounding, so both are held to the same
    chain in float64. A layer replaced by a new tensor (not written in place) must not leave
    the kept chain's weights behind."""
    torch.manual_seed(0)
    d = Diffusion(obs_dim=4, action_dim=3, steps=steps).eval()
    obs = 3.0 * torch.randn(6, 4)

    def assert_both_are_the_float64_chain(noise_free: torch.Tensor) -> None:
        from_zero = d.sample(obs, x_T=torch.zeros(6, 3), stochastic=False)
        reference = _float64_chain(d, obs)
        tol = _chain_tolerance(d, reference)
        torch.testing.assert_close(noise_free.double(), reference, rtol=0, atol=tol)
        torch.testing.assert_close(from_zero.double(), reference, rtol=0, atol=tol)

    with torch.no_grad():
        noise_free = d.sample(obs, stochastic=False)
        assert noise_free.abs().max() > 0.1, "a chain whose output is ~0 would hide a wrong fold"
        assert_both_are_the_float64_chain(noise_free)
        out = d.eps_net.net[4]
        out.weight = torch.nn.Parameter(2.0 * out.weight)
        replaced = d.sample(obs, stochastic=False)
        assert not torch.allclose(replaced, noise_free, rtol=1e-3)
        assert_both_are_the_float64_chain(replaced)
