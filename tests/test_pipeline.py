"""Pipeline-order decoding: the oracle's own steps rebuild its assignment, the masks hold every
constraint, and a policy that decodes this way refuses to decide without the state."""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable

import numpy as np
import pytest
import torch

from policies.env import EnvConfig, SwarmEnv
from policies.env.assignment import LEADER, Assignment
from policies.env.decision import DecisionState, StageTable, execute, stage_path, stage_terms
from policies.maddpg import MADDPGConfig, actor_input_dim
from policies.oracle import solve
from policies.pipeline import (
    VALUE_SCALE,
    Step,
    context_dim,
    decode,
    expert_steps,
    lookahead,
    step_features,
    terminal_constants,
)
from policies.runtime import ActorPolicy, decide
from policies.system_model import SystemConfig


def states(n_uavs: int, count: int, seed: int = 0, model: tuple[str, int] = ("alexnet", 224)):
    env = SwarmEnv(EnvConfig(system=SystemConfig(n_uavs=n_uavs), models=(model,)))
    for k in range(count):
        env.reset(seed=seed * 1000 + k)
        yield env.decision


def follow(labels: list[int]):
    """A scorer that puts all its weight on the given grid entries, one per call."""
    moves = iter(labels)

    def score(features: np.ndarray, mask: np.ndarray) -> np.ndarray:
        out = np.zeros(mask.size)
        out[next(moves)] = 1.0
        return out.reshape(mask.shape)

    return score


def test_the_oracles_steps_are_allowed_moves_and_rebuild_its_assignment() -> None:
    seen_stages = set()
    for state in states(5, 25):
        best = solve(StageTable.build(state)).assignment
        labels = []
        for step, label, features, mask in expert_steps(state, best):
            want_features, want_mask = step_features(state, step)
            assert np.array_equal(mask, want_mask) and np.array_equal(features, want_features)
            assert mask.reshape(-1)[label], (step, label)
            labels.append(label)
        assert decode(state, follow(labels)) == best
        seen_stages.add(len(best.uavs))
    assert len(seen_stages) >= 2, "the states should hold pipelines of several lengths"


def test_the_two_stage_flag_is_a_stage_home_then_another_uav_finishing_alone() -> None:
    """Column block 3 of the look-ahead, against its definition one (v, b) at a time."""
    def home(state: DecisionState, u: int, a: int, b: int) -> bool:
        """(a, b] on u with the result sent home keeps C3-C7."""
        return b > a and bool(stage_terms(state, np.array(u), np.array(a), np.array(b),
                                          np.array(LEADER)).feasible)

    flags = 0
    for state in states(3, 30):
        n, n_blocks = state.n_uavs, state.n_blocks
        n_cuts = n_blocks + 1
        got = lookahead(state, terminal_constants(state)).rows[:, 3 * n_cuts:]
        for v in range(n):
            for b in range(n_cuts):
                want = any(home(state, v, b, c) and home(state, w, c, n_blocks)
                           for c in range(b + 1, n_cuts) for w in range(n) if w != v)
                assert got[v, b] == want, (v, b)
                flags += want
    assert flags > 0, "the states should hold two-stage completions"


def test_an_empty_assignment_is_one_move_from_the_leader() -> None:
    state = next(states(3, 1))
    [(step, label, _, _)] = list(expert_steps(state, Assignment()))
    assert step == Step.first() and label == LEADER * (state.n_blocks + 1)
    assert decode(state, follow([label])) == Assignment()


def test_every_stage_a_decoded_pipeline_hands_on_keeps_the_constraints() -> None:
    """Whatever the scores, masked moves are feasible: only the last stage's return home can
    fail (a holder left with no feasible move), and then `execute` cuts there."""
    rng = np.random.default_rng(0)
    whole = 0
    for state in states(5, 30, seed=1):
        asg = decode(state, lambda f, m: rng.normal(size=m.shape))
        path = stage_path(asg) if asg.uavs else []
        for u, a, b, v in path[:-1]:
            assert stage_terms(state, np.array(u), np.array(a), np.array(b), np.array(v)).feasible
        whole += execute(state, asg).executed == asg
    assert whole >= 25


def test_features_mask_used_followers_and_earlier_cuts() -> None:
    state = next(states(5, 1))
    step = Step(holder=2, start=3, used=(2, 4), prefix=(0.0, 0.0))
    features, mask = step_features(state, step)
    assert features.shape == (5, context_dim(5, state.n_blocks + 1))
    assert not mask[[2, 4]].any()  # the holder and a follower that has run
    assert not mask[:, : step.start + 1].any()  # a stage ends after its start


def test_a_pipeline_policy_needs_the_decision_state() -> None:
    config = MADDPGConfig(actor="mlp", hidden=8, decoder="pipeline", expert="oracle")
    env = SwarmEnv(EnvConfig(system=SystemConfig(n_uavs=3), models=(("alexnet", 224),)))
    observations, _ = env.reset(seed=0)
    n_actions = env.n_actions
    actor = torch.nn.Linear(actor_input_dim(config, 3, env.obs_dim, n_actions), n_actions)
    policy = ActorPolicy(actor, env.possible_agents, "pipeline")
    with pytest.raises(ValueError, match="decision state"):
        policy.act(observations)
    actions = policy.bound(env).act(observations)
    obs = np.stack([observations[a] for a in env.possible_agents])
    assert [actions[a] for a in env.possible_agents] == list(
        decide(actor, "pipeline", obs, env.decision))


def test_a_pipeline_checkpoint_decides_the_same_from_disk_and_from_the_bus(tmp_path) -> None:
    """The bytes a push carries rebuild the pipeline actor, and bound to the leader's env
    it decides exactly as the checkpoint loaded from disk; unbound it refuses."""
    from policies.actors import make_actor
    from policies.checkpoint import PolicyMeta, load_policy, save_policy
    from swarmctl.dnn.policy_push import checkpoint_weights
    from vehicles_sim.compute.actor_weights import policy_from_weights

    env = SwarmEnv(EnvConfig(system=SystemConfig(n_uavs=4), models=(("alexnet", 224),)))
    config = MADDPGConfig(actor="mlp", hidden=16, decoder="pipeline", expert="oracle")
    torch.manual_seed(0)
    actor = make_actor("mlp", actor_input_dim(config, 4, env.obs_dim, env.n_actions),
                       env.n_actions, hidden=16)
    save_policy(tmp_path, actor, PolicyMeta("maddpg", config, env.possible_agents, env.obs_dim,
                                            env.n_actions, made_by="tests"))
    data, kind, obs_shape, act_shape = checkpoint_weights(tmp_path)
    assert (kind, obs_shape, act_shape) == ("mlp", (env.obs_dim,), (env.n_actions,))
    from_bus = policy_from_weights(data, env=env)
    from_disk = load_policy(tmp_path, env)
    for seed in range(5):
        observations, _ = env.reset(seed=seed)
        assert from_bus.act(observations) == from_disk.act(observations)
    with pytest.raises(ValueError, match="decision state"):
        policy_from_weights(data).act(observations)
    with pytest.raises(ValueError, match="declares a 'diffusion' actor"):
        policy_from_weights(data, "diffusion")


def estimate_columns(n_uavs: int, n_cuts: int, k: int) -> slice:
    """Where `LookAhead.to_go` estimate k sits in a feature row: after the shared context
    (4 + 2N), the stage values, the mask, the end totals and the four fixed look-ahead rows."""
    start = 4 + 2 * n_uavs + (7 + k) * n_cuts
    return slice(start, start + n_cuts)


def test_the_one_stage_estimate_is_the_utility_of_that_pipeline_as_the_env_scores_it() -> None:
    """At the first step, estimate 0 of "the leader hands the raw data to v" is the best U the
    environment gives v running one stage (0, c] alone; the leader's row is U of ending at b."""
    checked = 0
    for state in states(4, 20, seed=2):
        n_cuts = state.n_blocks + 1
        features, mask = step_features(state, Step.first())
        got = features[:, estimate_columns(4, n_cuts, 0)] * VALUE_SCALE

        def utility(assignment: Assignment, state: DecisionState = state) -> float:
            out = execute(state, assignment)
            return out.utility if out.executed == assignment else -np.inf

        for v in range(1, 4):
            if not mask[v, 0]:
                continue
            want = max(utility(Assignment((v,), (c,))) for c in range(1, n_cuts))
            if np.isfinite(want):
                assert got[v, 0] == pytest.approx(want, abs=1e-6), v
                checked += 1
        for b in np.flatnonzero(mask[LEADER, 1:]) + 1:
            assert got[LEADER, b] == pytest.approx(utility(Assignment((LEADER,), (b,))), abs=1e-6)
    assert checked > 10


def test_the_chain_estimate_is_the_best_chain_of_home_bound_stages_any_uav_may_repeat() -> None:
    """Estimate 1 at the first step against an enumeration of every chain of at most N
    stages, each stage priced by `stage_terms` as if sent home, any UAV running any of them.
    The states must hold chains of three stages or more that beat every shorter one."""
    def home(state: DecisionState, u: int, a: int, b: int) -> np.ndarray:
        terms = stage_terms(state, np.array(u), np.array(a), np.array(b), np.array(LEADER))
        return terms.value if b > a and terms.feasible else np.full(2, -np.inf)

    def chains(state: DecisionState, stages: int) -> Callable[[int, int], np.ndarray]:
        """(v, c) -> the best chain in both channels: v runs (0, c], then `stages` more."""
        const, n_blocks = terminal_constants(state), state.n_blocks

        @functools.cache
        def after(p: int, left: int) -> np.ndarray:
            out = np.array([const[p] if 0 < p < n_blocks else -np.inf,
                            const[p] if p == n_blocks else -np.inf])
            for w, d in itertools.product(range(state.n_uavs), range(p + 1, n_blocks + 1)):
                if left:
                    out = np.maximum(out, home(state, w, p, d) + after(d, left - 1))
            return out

        return lambda v, c: home(state, v, 0, c) + after(c, stages)

    compared = longer = 0
    for state in states(4, 12, seed=3, model=("yolov5s", 320)):
        n_cuts = state.n_blocks + 1
        features, mask = step_features(state, Step.first())
        got = features[:, estimate_columns(4, n_cuts, 1)] * VALUE_SCALE
        raw = stage_terms(state, np.array(LEADER), np.array(0), np.array(0), np.arange(4)).value
        full, short = chains(state, 3), chains(state, 1)
        for v in np.flatnonzero(mask[1:, 0]) + 1:
            want = np.max(raw[:, v] + np.max([full(v, c) for c in range(1, n_cuts)], axis=0))
            if np.isfinite(want):
                assert got[v, 0] == pytest.approx(want, abs=1e-6), v
                compared += 1
                two = np.max(raw[:, v] + np.max([short(v, c) for c in range(1, n_cuts)], axis=0))
                longer += bool(want > two + 1e-9)
    assert compared >= 10 and longer >= 1, (compared, longer)


def test_the_look_ahead_and_first_step_read_the_same_floats_as_stage_terms_calls_of_their_own(
        ) -> None:
    """`lookahead` scores every stage sent home in one `stage_terms` call over UAVs and cut
    pairs and reduces it per start cut. Its finish, finish-value and furthest-cut rows and
    the first step's moves must be what a call per stage (v, b, c) and one call over the
    first step's (b, v) give, to the last bit."""
    for state in states(4, 8, seed=5, model=("yolov5s", 320)):
        n, n_blocks = state.n_uavs, state.n_blocks
        n_cuts = n_blocks + 1
        ahead = lookahead(state, terminal_constants(state))
        first = stage_terms(state, np.array(LEADER), np.array(0), np.arange(n_cuts)[:, None],
                            np.arange(n)[None, :])
        assert np.array_equal(ahead.first_value, first.value)
        assert np.array_equal(ahead.first_feasible, first.feasible)
        finish, value, furthest = (ahead.rows[:, k * n_cuts:(k + 1) * n_cuts] for k in range(3))
        for v, b in itertools.product(range(n), range(n_cuts)):
            home = [stage_terms(state, np.array(v), np.array(b), np.array(c), np.array(LEADER))
                    for c in range(n_cuts)]
            ok = [c for c in range(b + 1, n_cuts) if home[c].feasible]
            assert finish[v, b] == (n_blocks in ok)
            want = float(home[n_blocks].value[1]) / VALUE_SCALE if n_blocks in ok else 0.0
            assert value[v, b] == np.float32(want)
            assert furthest[v, b] == np.float32(max(ok, default=0) / n_blocks)


def test_the_shipped_policy_decides_as_its_chain_run_from_an_explicit_zero() -> None:
    """Decisions run the noise-free chain folded for speed (`Diffusion._noise_free`). On the
    shipped default policy it must pick every held-out state's pipeline as the textbook chain
    from x_T = 0 does: its rounding is ~1e-5, the closest top-two scores ~1e-3 apart."""
    from policies.checkpoint import load_policy
    from policies.evaluate import state_seed
    from policies.runtime import pipeline_inputs, with_agent_ids
    from policies.train import EnvSpec

    env = EnvSpec().make()
    policy = load_policy("default", env)
    diffusion = policy.actor.diffusion

    def scorer(rows: torch.Tensor, textbook: bool) -> Callable[..., np.ndarray]:
        def score(features: np.ndarray, mask: np.ndarray) -> np.ndarray:
            x = pipeline_inputs(rows, torch.from_numpy(features))
            zero = torch.zeros(len(x), diffusion.action_dim) if textbook else None
            with torch.no_grad():
                return diffusion.sample(x, x_T=zero, stochastic=False).numpy()
        return score

    built = 0
    for k in range(40):
        observations, _ = env.reset(seed=state_seed(0, k))
        obs = np.stack([observations[a] for a in policy.agents]).astype(np.float32)
        rows = with_agent_ids(torch.from_numpy(obs))
        fast = decode(env.decision, scorer(rows, textbook=False))
        assert fast == decode(env.decision, scorer(rows, textbook=True)), k
        built += len(fast.uavs) > 1
    assert built >= 5, "the states should include pipelines of several stages"
