"""The any-swarm policy: one set of weights at every N and DNN, equivariant to the followers'
order, teacher steps that rebuild the teacher's pipeline, and a fit that learns something the
system model's own estimate does not."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
import torch

from policies.env.assignment import LEADER, Assignment
from policies.env.decision import StageTable, execute
from policies.evaluate import state_seed
from policies.oracle import solve
from policies.set_actor import (
    ENTRY_FEATURES,
    PRIOR_COLUMN,
    SetConfig,
    SetPolicy,
    decode_tokens,
    kept_tokens,
    load_set_policy,
    make_scorer,
    save_set_policy,
)
from policies.set_train import TeacherSpec, collect, fit, teacher, teacher_steps, train_seed
from policies.train import EnvSpec
from tests.test_relabel import renumbered_decision


def untrained(actor: str = "mlp") -> SetPolicy:
    with torch.random.fork_rng():
        torch.manual_seed(3)
        return SetPolicy(make_scorer(SetConfig(actor=actor, hidden=16, diffusion_steps=2)))


@pytest.mark.parametrize(("n_uavs", "model", "size"), [(2, "yolov5s", 640), (5, "alexnet", 224),
                                                       (9, "vgg16", 224), (40, "yolov5s", 320)])
def test_one_set_of_weights_decides_at_any_swarm_size_and_dnn(
        n_uavs: int, model: str, size: int) -> None:
    policy = untrained("diffusion")
    env = EnvSpec(n_uavs=n_uavs, model=model, input_size=size).make()
    for k in range(3):
        env.reset(seed=state_seed(8, k))
        chosen = policy.choose(env.decision)
        assert LEADER not in chosen.uavs[1:] and len(set(chosen.uavs)) == len(chosen.uavs)
        assert execute(env.decision, chosen).executed == chosen  # every stage feasible


class Hinted(torch.nn.Module):
    """The relaxed-chain estimate (token column 3) plus a random network's say on every
    feature: decisions that hand the data on, and read every column."""

    def __init__(self) -> None:
        super().__init__()
        self.noise = untrained().scorer

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        return tokens[..., 3] + 0.3 * self.noise(tokens)


def test_renumbering_the_followers_renumbers_the_decision() -> None:
    policy = SetPolicy(Hinted())
    env = EnvSpec(n_uavs=7).make()
    rng = np.random.default_rng(0)
    multi = 0
    for k in range(8):
        env.reset(seed=state_seed(9, k))
        state = env.decision
        order = np.concatenate([[0], 1 + rng.permutation(6)])
        inverse = np.argsort(order)
        chosen = policy.choose(state)
        renamed = Assignment(tuple(int(inverse[u]) for u in chosen.uavs), chosen.split_points)
        assert policy.choose(renumbered_decision(state, order)) == renamed
        multi += len(chosen.uavs) > 1
    assert multi >= 1, "some decisions should hand the data on"


def follow(labels: Iterator[int]) -> Callable[[np.ndarray], np.ndarray]:
    """A scorer that puts all its weight on the given token, one per call."""
    def score(tokens: np.ndarray) -> np.ndarray:
        out = np.zeros(len(tokens))
        out[next(labels)] = 1.0
        return out
    return score


def test_the_teachers_steps_rebuild_the_teachers_pipeline() -> None:
    env = EnvSpec(n_uavs=6).make()
    lengths = set()
    for k in range(10):
        env.reset(seed=state_seed(4, k))
        best = solve(StageTable.build(env.decision)).assignment
        labels = iter([label for _, label in teacher_steps(env.decision, best)])
        assert decode_tokens(env.decision, follow(labels)) == best
        lengths.add(len(best.uavs))
    assert len(lengths) >= 2


@pytest.mark.parametrize("actor", ["mlp", "diffusion"])
def test_a_fit_learns_the_teachers_moves(actor: str) -> None:
    """On 40 states at N = 6 the fit must halve the cross-entropy of the teacher's moves
    (an untrained scorer, the system model's estimate alone, starts at 1.7) and decide as
    the teacher on most of them. The estimate alone already picks the teacher's move first
    (with ties) in 57 of the 64 steps, so the likelihood is what shows the learning."""
    spec = TeacherSpec(sizes=(6,), models=(("yolov5s", 640),))
    steps = collect(spec, 40, seed=1)
    config = SetConfig(actor=actor, hidden=64, diffusion_steps=2)
    scorer, logs = fit(steps, config, epochs=40, seed=0, batch=8)
    assert logs[-1].loss < 0.5 * logs[0].loss, [round(log.loss, 3) for log in logs]
    env = EnvSpec(n_uavs=6).make()
    policy, same = SetPolicy(scorer), 0
    for k in range(40):
        env.reset(seed=train_seed(1, k))
        same += policy.choose(env.decision) == teacher(env.decision, spec)
    assert same >= 30


def test_a_saved_policy_loads_with_the_same_scores(tmp_path: Path) -> None:
    policy = untrained("diffusion")
    save_set_policy(tmp_path, policy.scorer, SetConfig(actor="diffusion", hidden=16,
                                                       diffusion_steps=2), "gdm-set", "test")
    back = load_set_policy(tmp_path)
    tokens = np.random.default_rng(0).normal(size=(30, ENTRY_FEATURES)).astype(np.float32)
    assert np.array_equal(back.score(tokens), policy.score(tokens))
    assert back.name == "gdm-set"


@pytest.mark.parametrize("actor", ["mlp", "diffusion"])
def test_a_moves_score_reads_its_own_steps_moves_and_no_padding(actor: str) -> None:
    """The pooled context: a move's score changes when another move of its step goes,
    and does not when its step sits zero-padded in a batch beside a wider one."""
    with torch.random.fork_rng():
        torch.manual_seed(11)
        scorer = make_scorer(SetConfig(actor=actor, hidden=16, diffusion_steps=2)).eval()
        with torch.no_grad():
            for p in scorer.parameters():
                p.normal_(0.0, 0.5)
    rng = np.random.default_rng(2)
    a = torch.from_numpy(rng.normal(size=(7, ENTRY_FEATURES)).astype(np.float32))
    b = torch.from_numpy(rng.normal(size=(12, ENTRY_FEATURES)).astype(np.float32))
    batch = torch.zeros(2, 12, ENTRY_FEATURES)
    batch[0, :7], batch[1] = a, b
    valid = torch.zeros(2, 12, dtype=torch.bool)
    valid[0, :7], valid[1] = True, True
    with torch.no_grad():
        alone, padded = scorer(a), scorer(batch, valid)
        fewer = scorer(a[1:])
    torch.testing.assert_close(padded[0, :7], alone, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(padded[1], scorer(b).detach(), rtol=1e-5, atol=1e-5)
    assert (fewer - alone[1:]).abs().max() > 1e-3


def test_a_first_round_set_policy_is_refused_with_the_way_out(tmp_path: Path) -> None:
    import json

    policy = untrained()
    save_set_policy(tmp_path, policy.scorer, SetConfig(actor="mlp", hidden=16), "mlp-set", "t")
    meta = json.loads((tmp_path / "policy.json").read_text())
    del meta["architecture"]
    (tmp_path / "policy.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="architecture 1.*train it again"):
        load_set_policy(tmp_path)


def test_the_moves_kept_for_the_scorer_are_the_estimates_best_with_ties_kept() -> None:
    tokens = np.zeros((6, ENTRY_FEATURES), np.float32)
    tokens[:, PRIOR_COLUMN] = [-2.0, 0.0, -1.0, -1.0, -3.0, -0.5]
    assert kept_tokens(tokens, 3).tolist() == [1, 2, 3, 5]  # the third best ties with the fourth
    assert kept_tokens(tokens, 10).tolist() == list(range(6))
    order = np.array([4, 2, 0, 5, 3, 1])  # the followers renumbered: the same moves survive
    assert sorted(order[kept_tokens(tokens[order], 3)].tolist()) == [1, 2, 3, 5]
    scores = untrained().bound(None).score(tokens)
    fewer = SetPolicy(untrained().scorer, keep=2).score(tokens)
    assert np.isfinite(scores).all()
    assert np.isneginf(fewer[[0, 2, 3, 4]]).all() and np.isfinite(fewer[[1, 5]]).all()


@pytest.mark.parametrize(("actor", "steps"), [("mlp", 1), ("diffusion", 1), ("diffusion", 5)])
def test_decisions_run_the_torch_scorers_equations_in_numpy(actor: str, steps: int) -> None:
    """`SetPolicy.score` runs the scorer's weights through `policies.set_numpy`. With weights
    far from the untrained zero correction, every token's score must be the torch module's
    to float32 rounding, and a step of one token must score as it does among others."""
    with torch.random.fork_rng():
        torch.manual_seed(5)
        scorer = make_scorer(SetConfig(actor=actor, hidden=32, diffusion_steps=steps)).eval()
        with torch.no_grad():
            for p in scorer.parameters():
                if p.requires_grad:
                    p.normal_(0.0, 0.4)
    policy = SetPolicy(scorer)
    rng = np.random.default_rng(4)
    for k in (1, 9, 200):
        tokens = rng.normal(size=(k, ENTRY_FEATURES)).astype(np.float32)
        with torch.no_grad():
            want = scorer(torch.from_numpy(tokens)).numpy()
        got = policy.forward(tokens)
        assert got.dtype == np.float32 and got.shape == (k,)
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)
        assert np.abs(want).max() > 1.0  # the correction is far from its zero start


def test_the_shipped_set_policies_decide_in_numpy_as_through_torch() -> None:
    """The same pipelines, state by state, from the shipped any-swarm policies' numpy path
    and their torch modules, on held-out states at three sizes."""
    from policies.checkpoint import PRETRAINED_DIR

    for name, n_uavs in (("gdm-set", 9), ("mlp-set-rl", 32), ("gdm-set-rl", 12)):
        fast = load_set_policy(PRETRAINED_DIR / name)
        slow = SetPolicy(fast.scorer, forward=lambda t, s=fast.scorer: s(
            torch.from_numpy(t)).detach().numpy())
        env = EnvSpec(n_uavs=n_uavs).make()
        for k in range(6):
            env.reset(seed=state_seed(61, k))
            assert fast.choose(env.decision) == slow.choose(env.decision), (name, k)


@pytest.mark.parametrize("n_uavs", [5, 24])
def test_an_untrained_scorer_started_from_estimate_1_decides_as_decoder_only(
        n_uavs: int) -> None:
    """`prior_estimate=1` starts the score from the relaxed chain's estimate, the one the
    decoder without weights arg-maxes, and keeps the moves ranked by it: with the learned
    correction still zero, every pipeline is the decoder's."""
    from policies.pipeline import decode_without_weights

    policy = SetPolicy(make_scorer(SetConfig(actor="mlp", hidden=16, prior_estimate=1)), keep=8)
    env = EnvSpec(n_uavs=n_uavs).make()
    for k in range(8):
        env.reset(seed=state_seed(12, k))
        assert policy.choose(env.decision) == decode_without_weights(env.decision), k
    with pytest.raises(ValueError, match="prior_estimate 2"):
        make_scorer(SetConfig(actor="mlp", prior_estimate=2))
