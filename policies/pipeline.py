"""Pipeline-order decoding: the split decision made one stage at a time, as the data moves.

The independent decoder lets every agent name its cut from its observation alone, and a joint
action is right only if all N guesses agree (measured: 89 % of the agents right, 40 % of the
joint actions). Here the agents decide in the order the data reaches them, the way the
oracle's dynamic programme builds a pipeline: the UAV holding the tensor at cut `start`
(first the leader, with the raw data) picks where its stage ends, b, and who runs next, v
(v = the leader: the result goes home). Its action in the environment's sense is still its
own cut, b; v is what it hands on. Every agent scores its own row of the (v, b) grid, "take
over from the holder at cut b", from its observation plus what the holder tells it: the
cut, who has run already, and the system model's value and constraints (C3-C7) of each
stage it could be handed. Moves that break a constraint are masked out, so a decoded
pipeline never stops on a constraint the agents could have seen. A one-stage look-ahead per
(v, b) tells each row whether v could finish the task alone from cut b and how far it could
get: without it, a pipeline that runs out of followers before L was the costliest mistake
(an incomplete task costs about 0.4 of U; measured offline with the same data and budget:
74 % of the oracle's utility without it, 93 % with it). A flag per (v, b) says whether two
stages could finish from there, and two estimates say what U the pipeline could end with
if v takes over at b (`LookAhead`).

Grid entries are indexed v * (L + 1) + b. From the leader at cut 0, (v = leader, b = 0)
means "assign nothing"; (v = follower, b = 0) is the leader forwarding the raw data.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from policies.env.assignment import LEADER, Assignment
from policies.env.decision import DecisionState, stage_path, terminal_constant
from policies.stage_kernel import StageModel

VALUE_SCALE = 0.1
"""Stage values are O(0.1) of U; divided by this they are O(1) inputs."""


LOOKAHEAD_ROWS = 6
"""Features per cut from `lookahead`: four fixed per decision, two estimates per step."""


def context_dim(n_uavs: int, n_actions: int) -> int:
    """Length of the per-agent step features `step_features` adds to the observation."""
    return 4 + 2 * n_uavs + (3 + LOOKAHEAD_ROWS) * n_actions


def estimate_columns(n_uavs: int, n_actions: int, estimate: int) -> slice:
    """Where `LookAhead` estimate 0 or 1 of every cut sits in a `step_features` row: after
    the step context, the holder and used one-hots, the value, mask and end-total rows and
    the four fixed look-ahead rows."""
    start = 4 + 2 * n_uavs + (3 + LOOKAHEAD_ROWS - 2 + estimate) * n_actions
    return slice(start, start + n_actions)


@dataclass(frozen=True)
class LookAhead:
    """What a decision's moves can lead to, computed once per decision.

    `rows` (N, 4 (L+1)): for every UAV v and cut b, whether v alone can run (b, L] and send
    the result home under C3-C7, that stage's value, the furthest cut c for which v can run
    (b, c] and return (a fraction of L), and whether two stages can finish: v runs (b, c]
    and another UAV finishes alone from c.

    `to_go` (estimate, channel, N, L+1): two estimates of what U gains after v takes over
    the data at cut b, in both channels of `StageTerms.value` with the terminal constant of
    where they end. Estimate 0: v runs one stage of its choice and sends the result home.
    Estimate 1: the best chain of at most N stages from there, every stage priced as if its
    result went home, and with the oracle's rule that a UAV runs one stage at most dropped
    (any UAV may run any later stage). A step adds the value so far and the move's own stage
    value (`_moves`). Neither is the oracle: arg-maxed on their own, as a decoder, they reach 88 %
    and 89 % of its utility on the 200 held-out states of `swarmctl eval` (the greedy, 68 %).

    The two-stage flag and estimate 1 read stages as they would be with the result sent home:
    the rate to the next UAV differs from the rate to the leader, so they are hints, not
    guarantees (the masks are exact). The flag is there because a pipeline that needs three or
    more UAVs had no sign of it in the one-stage look-ahead: in most of the states the oracle
    completes and the one-stage policy did not, no follower could finish alone from any cut
    the holder could reach, and the holder ended the pipeline at L - 1. The estimates are
    there because the policy's costliest misses were incomplete tasks ended early (the leader
    running (0, 9] where a follower could run (0, 18]) and completions that need a chain.
    """

    rows: np.ndarray
    to_go: np.ndarray
    first_value: np.ndarray
    """(channel, L+1, N): `StageTerms.value` of the first step's moves (leader, 0, b, v)."""
    first_feasible: np.ndarray
    """(L+1, N): their `StageTerms.feasible`."""
    model: StageModel
    """The decision's stage equations, compiled: every later step's moves are scored by it."""


def lookahead(state: DecisionState, const: np.ndarray) -> LookAhead:
    """The `LookAhead` of one decision (`const`: `terminal_constants`): every stage (v, b, c)
    sent home scored once, each per-(v, b) quantity a reduction over c, and the first step's
    moves; compiled (`policies.stage_kernel`, docs/learning.md, "Sixth round")."""
    model = StageModel(state)
    rows, to_go, first_value, first_feasible = model.lookahead(const, VALUE_SCALE)
    return LookAhead(rows, to_go, first_value, first_feasible, model)


@dataclass(frozen=True)
class Step:
    """Where the pipeline stands when the holder decides: it holds the tensor at cut `start`,
    the followers in `used` have run, and `prefix` is the value (both channels of
    `StageTerms.value`) of the stages so far."""

    holder: int
    start: int
    used: tuple[int, ...]
    prefix: tuple[float, float]

    @classmethod
    def first(cls) -> Step:
        return cls(LEADER, 0, (), (0.0, 0.0))


def step_features(state: DecisionState, step: Step) -> tuple[np.ndarray, np.ndarray]:
    """(features (N, context_dim) float32, mask (N, L+1) bool): agent v's row describes the
    move "the holder ends its stage at b and hands to v" for every b. One step on its own;
    `decode` and `expert_steps` walk a whole pipeline with the look-ahead computed once."""
    const = terminal_constants(state)
    features, mask, _ = _moves(state, step, lookahead(state, const), const)
    return features, mask


def relabelled_feature_columns(order: np.ndarray, n_actions: int) -> np.ndarray:
    """(..., context_dim) int: `relabelled_columns` for a `step_features` row. Only the shared
    holder and used one-hots name UAVs; everything after them is the row's own agent's."""
    n = order.shape[-1]
    rest = np.arange(4 + 2 * n, context_dim(n, n_actions))
    lead = order.shape[:-1]
    return np.concatenate([np.broadcast_to(np.arange(4), (*lead, 4)), 4 + order, 4 + n + order,
                           np.broadcast_to(rest, (*lead, len(rest)))], axis=-1)


@dataclass(frozen=True)
class Moves:
    """Every move open to the holder at one step, grid-indexed [b, v]: end the stage at b
    and hand to v (v = the leader: send the result home)."""

    mask: np.ndarray
    """(L+1, N) bool: the move is a stage under C3-C7 and v may run next."""
    both: np.ndarray
    """(2, L+1, N): the stage's value in both channels of `StageTerms.value`."""
    value: np.ndarray
    """(L+1, N): the value in the channel U ends in at b (channel 1 at L); 0 where masked."""
    end_total: np.ndarray
    """(L+1,): U, exactly, if the holder ends the pipeline at b and sends the result home."""


def moves(state: DecisionState, step: Step, ahead: LookAhead, const: np.ndarray) -> Moves:
    """The `Moves` of one step (`ahead`: the decision's `lookahead`; `const`:
    `terminal_constants`). From the leader at cut 0, (b = 0, v = leader) is "assign
    nothing", worth `const[0]`."""
    n, n_blocks = state.n_uavs, state.n_blocks
    n_cuts = n_blocks + 1
    at_start = step.holder == LEADER and step.start == 0
    if at_start:
        both, feasible = ahead.first_value, ahead.first_feasible
    else:
        both, feasible = ahead.model.step_terms(step.holder, step.start)
    value = np.concatenate([both[0, :n_blocks], both[1, n_blocks:]])  # (b, v), U's channel at b
    free = np.ones(n, bool)  # who may run next
    free[list(step.used)] = False
    if step.holder != LEADER:
        free[step.holder] = False
    mask = np.zeros((n_cuts, n), bool)
    first_end = step.start if at_start else step.start + 1
    mask[first_end:] = feasible[first_end:] & free
    value = np.where(mask, value, 0.0)
    prefix = np.asarray(step.prefix)
    # The prefix in the channel U ends in at b (channel 1 at L, where the task completes).
    so_far = np.concatenate([np.full(n_blocks, prefix[0]), prefix[1:]])
    end_total = so_far + value[:, LEADER] + const
    if at_start:  # the "assign nothing" move
        mask[0, LEADER], value[0, LEADER], end_total[0] = True, 0.0, const[0]
    return Moves(mask, both, value, end_total)


def _moves(state: DecisionState, step: Step, ahead: LookAhead, const: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`step_features` plus every move's stage value, (2, L+1, N) in both channels of
    `StageTerms.value` (what `advance` adds to the prefix)."""
    n, n_blocks = state.n_uavs, state.n_blocks
    n_cuts = n_blocks + 1
    grid = moves(state, step, ahead, const)
    mask, value, end_total = grid.mask, grid.value, grid.end_total
    prefix = np.asarray(step.prefix)
    shared = 4 + 2 * n
    rows = np.zeros((n, context_dim(n, n_cuts)))
    rows[:, :4] = (step.start / n_blocks, len(step.used) / n, prefix[0] / VALUE_SCALE,
                   prefix[1] / VALUE_SCALE)
    rows[:, 4 + step.holder] = 1.0
    rows[:, [4 + n + v for v in step.used]] = 1.0
    rows[:, shared: shared + n_cuts] = value.T / VALUE_SCALE
    rows[:, shared + n_cuts: shared + 2 * n_cuts] = mask.T
    rows[LEADER, shared + 2 * n_cuts: shared + 3 * n_cuts] = np.where(
        mask[:, LEADER], end_total, 0.0) / VALUE_SCALE
    fixed_end = estimate_columns(n, n_cuts, 0).start
    rows[:, shared + 3 * n_cuts: fixed_end] = ahead.rows
    estimates = estimate_totals(step, ahead, grid, const)
    rows[:, fixed_end:] = estimates.transpose(1, 0, 2).reshape(n, -1) / VALUE_SCALE
    return rows.astype(np.float32), mask.T.copy(), grid.both


def estimate_totals(step: Step, ahead: LookAhead, grid: Moves, const: np.ndarray
                    ) -> np.ndarray:
    """(estimate, N, L+1): U at the end of the pipeline, by each `LookAhead.to_go` estimate,
    if the holder hands to v at cut b. A v with no stage of its own to run ends the pipeline
    at b, as `decode` does, so it reads as ending there; so does the leader's row (the
    leader runs no stage after the first). Zero where the move is masked."""
    prefix = np.asarray(step.prefix)
    handed = prefix[:, None, None] + grid.both.transpose(0, 2, 1)  # [channel, v, b]
    total = np.max(handed[None] + ahead.to_go, axis=1)
    ended = np.where(grid.mask[:, LEADER], grid.end_total, prefix[0] + const[step.start])
    total = np.where(np.isfinite(total), total, ended)
    return np.where(grid.mask.T, total, 0.0)


def terminal_constants(state: DecisionState) -> np.ndarray:
    """`terminal_constant` at every cut: affine in the cut below L (gamma l_completed)."""
    n_blocks = state.n_blocks
    c0 = terminal_constant(state, 0)
    slope = terminal_constant(state, 1) - c0 if n_blocks > 1 else 0.0
    const = c0 + slope * np.arange(n_blocks + 1)
    const[n_blocks] = terminal_constant(state, n_blocks)
    return const


def advance(step: Step, end: int, nxt: int, value: np.ndarray) -> Step:
    """The step after the holder ran (start, end] and handed to `nxt`; `value` is that
    stage's value in both channels, (2,)."""
    prefix = (step.prefix[0] + float(value[0]), step.prefix[1] + float(value[1]))
    return Step(nxt, end, (*step.used, nxt), prefix)


ExpertStep = tuple[Step, int, np.ndarray, np.ndarray]
"""A teacher-forcing step: where the pipeline stands, the expert's grid label there, and
that step's features and mask (as `step_features` gives them)."""


def expert_steps(state: DecisionState, assignment: Assignment) -> Iterator[ExpertStep]:
    """The steps that build `assignment`, walked as `decode` walks its own moves: the
    look-ahead once, each step's features and the value it adds from the same `_moves`."""
    n_cuts = state.n_blocks + 1
    const = terminal_constants(state)
    ahead = lookahead(state, const)
    step = Step.first()
    path = stage_path(assignment) if assignment.uavs else [(LEADER, 0, 0, LEADER)]
    for u, a, b, v in path:
        assert (u, a) == (step.holder, step.start), "stage_path runs in pipeline order"
        features, mask, value = _moves(state, step, ahead, const)
        yield step, v * n_cuts + b, features, mask
        if v != LEADER:
            step = advance(step, b, v, value[:, b, v])


Scorer = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""(features (N, C), mask (N, L+1)) -> scores (N, L+1) of every agent's row."""


Move = tuple[int, int, np.ndarray]
"""(end, next UAV, the stage's value in both channels): one step's choice."""
Chooser = Callable[[Step, LookAhead, np.ndarray], Move | None]
"""(step, the decision's look-ahead, its terminal constants) -> the holder's move, or None
when it has none."""


def walk(state: DecisionState, choose: Chooser,
         prepared: tuple[LookAhead, np.ndarray] | None = None) -> Assignment:
    """Build the pipeline one step at a time from the leader, each step's move from
    `choose`, until a move sends the result home or the holder has no move (it then ends
    the pipeline before its own stage; `execute` returns the previous stage's result home,
    as it does for any broken stage). `prepared`: the decision's `lookahead` and
    `terminal_constants`, for callers that walk one decision many times."""
    const = terminal_constants(state) if prepared is None else prepared[1]
    ahead = lookahead(state, const) if prepared is None else prepared[0]
    step = Step.first()
    uavs: list[int] = []
    ends: list[int] = []
    for _ in range(state.n_uavs + 1):
        move = choose(step, ahead, const)
        if move is None:
            break
        end, nxt, value = move
        if end > step.start:
            uavs.append(step.holder)
            ends.append(end)
        if nxt == LEADER:
            break
        step = advance(step, end, nxt, value)
    return Assignment(tuple(uavs), tuple(ends))


def decode(state: DecisionState, score: Scorer) -> Assignment:
    """`walk` with each move the best-scoring unmasked grid entry of the agents' rows."""
    n_cuts = state.n_blocks + 1

    def choose(step: Step, ahead: LookAhead, const: np.ndarray) -> Move | None:
        features, mask, value = _moves(state, step, ahead, const)
        if not mask.any():
            return None
        scores = np.where(mask, score(features, mask), -np.inf)
        nxt, end = divmod(int(np.argmax(scores)), n_cuts)
        return end, nxt, value[:, end, nxt]

    return walk(state, choose)


def decode_without_weights(state: DecisionState) -> Assignment:
    """The pipeline decoder with nothing learned: every move is the arg-max of its
    `LookAhead` estimate 1 (the relaxed chain), read from the features a policy reads. What
    a learned actor adds is measured against this (`decoder-only` in `swarmctl eval`)."""
    n, n_cuts = state.n_uavs, state.n_blocks + 1
    columns = estimate_columns(n, n_cuts, 1)
    return decode(state, lambda features, mask: features[:, columns])
