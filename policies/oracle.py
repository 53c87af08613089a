"""The exact optimum of one split decision: the assignment maximising U (Eq. 19) under
C1-C7, by dynamic programming over (cut position, followers used, UAV holding the data).

State (p, S, u): the data has been run up to cut p, the followers in the bitmask S have taken
a stage, and UAV u holds the tensor at cut p and runs the next stage. A move picks that
stage's end b > p and the next UAV v (a follower outside S), or ends the pipeline (v = leader,
the result goes home). U splits into a sum of per-stage values (`StageTable.value`) plus a
constant that depends only on how far the pipeline got, so the best value of each state is
all the future needs. Two value channels run side by side: with the AoI term (used when the
pipeline reaches L) and without it (an incomplete task pays tau_max instead, Eq. 21).

`brute_force` enumerates every assignment and scores it with the environment's `stage_terms`
(looked up in the table) and `path_utility`; the tests check both agree.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from policies.env.assignment import LEADER, Assignment
from policies.env.decision import (
    StageTable,
    path_utility,
    stage_path,
    terminal_constant,
)

ORACLE_MAX_UAVS = 12
"""The largest swarm the DP is run for as a reference or a teacher: its value table grows
as 2^(N-1) (11 ms a decision at N = 12, 0.2 s at 16, 8 s and 4.4 GB at 20,
docs/learning.md); beyond it the beam search (`policies.search`) takes its place."""


@dataclass(frozen=True)
class OracleResult:
    assignment: Assignment
    utility: float


def solve(table: StageTable) -> OracleResult:
    """The best assignment of the decision behind `table` (the empty one if nothing fits)."""
    state = table.state
    n, n_blocks = state.n_uavs, state.n_blocks
    n_f = n - 1
    n_sets = 1 << n_f
    dummy = n_sets  # scatter target for moves that would reuse a follower
    value = np.full((2, n_blocks + 1, n_sets + 1, n), -np.inf)
    value[:, 0, 0, LEADER] = 0.0
    follower_bit = 1 << np.arange(n_f)  # follower v = k + 1 has bit k
    sets = np.arange(n_sets)
    reuses = (sets[:, None] & follower_bit[None, :]) != 0  # [S, k]: follower k+1 already in S
    targets = np.where(reuses, dummy, sets[:, None] | follower_bit[None, :])
    subsets = np.where(reuses, sets[:, None] ^ follower_bit[None, :], sets[:, None]).T
    followers = np.arange(1, n)[None, :]
    g = table.value
    const = np.array([terminal_constant(state, b) for b in range(n_blocks + 1)])
    channel = (np.arange(n_blocks + 1) == n_blocks).astype(int)  # AoI counts once complete
    # Last stage end b with any feasible move from (u, a): later ends cannot be reached.
    reach = np.asarray(table.feasible.any(axis=3))  # an array: numpy's stubs allow a scalar
    last_end = np.where(reach.any(axis=2), n_blocks - np.argmax(reach[:, :, ::-1], axis=2), -1)
    ceil_complete, ceil_incomplete = _ceilings(table, const)
    seed = greedy(table)  # a good incumbent from the start lets the bound prune early
    best: tuple[float, tuple[int, int, int, int] | None] = (seed.utility, None)
    for p in range(n_blocks):
        for u in range(n):
            first_end = p if (u == LEADER and p == 0) else p + 1
            stop = last_end[u, p] + 1
            if stop <= first_end:
                continue
            ceiling = (ceil_complete[p], ceil_incomplete)
            rows = _worth_expanding(value[:, p, :n_sets, u], subsets, u, ceiling, best[0])
            if rows.size == 0:
                continue
            ends_at = np.arange(first_end, stop)
            here = value[:, p, rows, u]  # [channel, R]
            stage = g[:, u, p, first_end:stop]  # [channel, b, v]
            # End the pipeline at b: the result goes back to the leader.
            ch = channel[ends_at]
            ends = here[ch] + stage[ch, np.arange(len(ends_at)), LEADER][:, None]  # [b, R]
            r = np.argmax(ends, axis=1)
            totals = ends[np.arange(len(ends_at)), r] + const[ends_at]
            i = int(np.argmax(totals))
            if totals[i] > best[0] and ends_at[i] > 0:
                best = (float(totals[i]), (int(ends_at[i]), int(rows[r[i]]), u, p))
            # Hand the tensor at cut b to a follower outside S.
            moves = here[:, None, :, None] + stage[:, :, None, 1:]  # [channel, b, R, k]
            at = (slice(None), slice(first_end, stop), targets[rows], followers)
            value[at] = np.maximum(value[at], moves)
    if best[1] is None:
        return seed
    return OracleResult(_backtrack(table, value, *best[1]), best[0])


def _ceilings(table: StageTable, const: np.ndarray) -> tuple[np.ndarray, float]:
    """Upper bounds on U for a pipeline that holds the data at cut p, given the value so far:
    per p when it goes on to complete, and once for any incomplete end.

    With the default signs (energy and time penalised) the rest of a complete pipeline
    still has to compute blocks p+1..L: at least that many cycles at the fastest UAV's speed
    and the cheapest UAV's energy per cycle. The only term that can add value is u3 (a UAV
    above the mean that spends energy evens the swarm out), bounded per UAV by its largest
    stage energy. Other signs fall back to each UAV's best stage value.
    """
    state, w = table.state, table.state.weights
    t = state.task
    n_blocks = state.n_blocks
    feasible = table.feasible.reshape(state.n_uavs, -1)
    if w.delta <= 0 and w.epsilon * w.beta >= 0 and w.theta <= 0:
        x, mean = state.u3_base()
        e_max = np.where(feasible, table.terms.energy_j.reshape(state.n_uavs, -1), 0.0).max(1)
        headroom = float(
            np.sum(-w.theta * np.clip(2.0 * (x - mean) * e_max / state.battery_j, 0.0, None))
        )
        rest = t.cum_cycles[-1] - t.cum_cycles
        time_lb = rest / state.compute_hz.max()
        energy_lb = state.energy_efficiency * state.compute_hz.min() ** 2 * rest
        complete = const[n_blocks] + headroom - w.epsilon * w.beta * time_lb + w.delta * energy_lb
        return complete, float(const[:n_blocks].max()) + headroom
    best_stage = np.where(feasible[None], table.value.reshape(2, state.n_uavs, -1), -np.inf)
    headroom = float(np.clip(best_stage.max(axis=(0, 2)), 0.0, None).sum())
    return np.full(n_blocks + 1, const[n_blocks] + headroom), float(
        const[:n_blocks].max()
    ) + headroom


def greedy(table: StageTable) -> OracleResult:
    """The paper's greedy benchmark on one decision: take the best one-stage assignment,
    then keep handing the data on to the (next UAV, cut) that scores best once ended there,
    while that improves U. No look-ahead: it can stop early or strand the task."""
    state = table.state
    g, n_blocks = table.value, state.n_blocks
    const = np.array([terminal_constant(state, b) for b in range(n_blocks + 1)])
    cuts = np.arange(n_blocks + 1)
    channel = (cuts == n_blocks).astype(int)
    # First stage: the leader computes (0, c], or forwards the raw data to follower v.
    forward = g[:, LEADER, 0, 0, :][:, :, None] + g[:, :, 0, :, LEADER]  # [channel, v, c]
    forward[:, LEADER] = g[:, LEADER, 0, :, LEADER]
    first = forward[channel, :, cuts].T + const  # [v, c]
    u, c = np.unravel_index(int(np.argmax(first)), first.shape)
    if first[u, c] <= const[0]:
        return OracleResult(Assignment(), float(const[0]))
    uavs, ends = [int(u)], [int(c)]
    prefix = np.zeros(2) if u == LEADER else g[:, LEADER, 0, 0, u]
    best_u = float(first[u, c])
    while ends[-1] < n_blocks:
        a, b = (ends[-2] if len(ends) > 1 else 0), ends[-1]
        hand_on = g[:, uavs[-1], a, b, :][:, :, None] + g[:, :, b, :, LEADER]  # [ch, v, c]
        hand_on[:, [LEADER, *uavs]] = -np.inf
        totals = prefix[channel][None, :] + hand_on[channel, :, cuts].T + const
        v, c = np.unravel_index(int(np.argmax(totals)), totals.shape)
        if totals[v, c] <= best_u:
            break
        best_u = float(totals[v, c])
        prefix = prefix + g[:, uavs[-1], a, b, v]
        uavs.append(int(v))
        ends.append(int(c))
    chosen = Assignment(tuple(uavs), tuple(ends))
    return OracleResult(
        chosen, path_utility(state, table.along(stage_path(chosen)), chosen.l_completed)
    )


def _worth_expanding(
    values: np.ndarray,
    subsets: np.ndarray,
    u: int,
    ceiling: tuple[float, float],
    best: float,
) -> np.ndarray:
    """Sets S worth expanding at one (cut, UAV): reachable; able, by an upper bound on what
    the rest of the pipeline adds, to beat the best assignment found so far; and not beaten
    in both channels by S minus one follower (which leaves strictly more followers for the
    rest). Dominance is transitive down the subset chain, so the pruning is exact.

    `subsets[k, S]` is S without follower k + 1, or S itself where k + 1 is not in S.
    """
    keep = np.isfinite(values[0])
    keep &= np.maximum(values[1] + ceiling[0], values[0] + ceiling[1]) >= best
    rows = np.flatnonzero(keep)
    if rows.size < 2:
        return rows
    sub = subsets[:, rows]  # [k, R]
    if u > 0:
        sub = np.delete(sub, u - 1, axis=0)  # u holds the data: it stays in S
    smaller = values[:, sub]  # [channel, k, R]
    here = values[:, rows][:, None, :]
    dominated = (sub != rows) & (smaller[0] >= here[0]) & (smaller[1] >= here[1])
    return rows[~dominated.any(axis=0)]


def _backtrack(
    table: StageTable, value: np.ndarray, end: int, s: int, u: int, p: int
) -> Assignment:
    """Rebuild the optimal path from the value table: each state's value is exactly its best
    predecessor's plus the stage's value (np.maximum keeps one operand bit for bit)."""
    completed = int(end == table.state.n_blocks)
    g = table.value[completed]
    stages = [(u, p, end)]
    while not (u == LEADER and p == 0):
        target = value[completed, p, s, u]
        s_prev = s & ~(1 << (u - 1))
        for p_prev, u_prev in itertools.product(range(p + 1), range(table.state.n_uavs)):
            if u_prev == u or not (u_prev == LEADER and p_prev == 0 or p_prev < p):
                continue
            if value[completed, p_prev, s_prev, u_prev] + g[u_prev, p_prev, p, u] == target:
                break
        else:
            raise AssertionError("no predecessor reproduces the optimal value")
        stages.append((u_prev, p_prev, p))
        u, p, s = u_prev, p_prev, s_prev
    stages.reverse()
    kept = [(uav, b) for uav, a, b in stages if b > a]  # drop the leader's raw send
    return Assignment(tuple(x for x, _ in kept), tuple(b for _, b in kept))


def brute_force(table: StageTable) -> OracleResult:
    """Score every assignment with `path_utility`: exponential, for checking `solve`."""
    state = table.state
    n, n_blocks = state.n_uavs, state.n_blocks
    best = OracleResult(Assignment(), terminal_constant(state, 0))
    for k in range(1, n + 1):
        for uavs in itertools.permutations(range(n), k):
            if LEADER in uavs[1:]:
                continue
            for cuts in itertools.combinations(range(1, n_blocks + 1), k):
                candidate = Assignment(uavs, cuts)
                terms = table.along(stage_path(candidate))
                if not terms.feasible.all():
                    continue
                u = path_utility(state, terms, candidate.l_completed)
                if u > best.utility:
                    best = OracleResult(candidate, u)
    return best
