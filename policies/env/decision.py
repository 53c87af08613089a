"""One split decision: its state, the value of every possible stage, and the outcome of an
assignment. The environment and the oracle both score assignments through `StageTable`, so
they cannot disagree.

A stage is UAV u running blocks (a, b] and sending what crosses cut b to the next UAV v, or
back to the leader when it is the last stage (v = LEADER). Everything the paper charges to a
stage is known once (u, a, b, v) is: its C7 time t_await + t_comp + t_trans (Eq. 23g, with
t_trans the transmission *by* u, as Eq. 10 defines it), its C3 memory, its C4/C5 energy and
its terms of u1, AoI and u3. When the leader does not compute, it still sends the raw data
to the first follower: the stage (LEADER, 0, 0, v), with no waiting and no computation.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from policies import system_model as sm
from policies.env.assignment import LEADER, Assignment
from policies.profile import ModelProfile
from policies.system_model import SystemConfig, UtilityWeights

Array = NDArray[np.float64]


@dataclass(frozen=True)
class TaskBlocks:
    """Per-block demands of one task: a model run on `data_bytes` of input."""

    cum_cycles: Array
    """(L+1,): cycles of blocks 1..c for cut c (c_{i,l} summed, Eq. 11)."""
    cum_memory: Array
    """(L+1,): bytes of blocks 1..c (m_{i,l} summed, C3)."""
    cut_bits: Array
    """(L+1,): bits W crossing cut c; c = 0 is the raw input, c = L the result."""

    @property
    def n_blocks(self) -> int:
        return len(self.cum_cycles) - 1


@dataclass(frozen=True)
class FrameDemand:
    """A profile as arrays: per block FLOPs, weight and activation bytes for one frame, and
    the bytes at each cut (0 = the input)."""

    input_bytes: float
    flops: Array
    param_bytes: Array
    activation_bytes: Array
    cut_bytes: Array

    @classmethod
    def of(cls, profile: ModelProfile) -> FrameDemand:
        blocks = profile.blocks
        return cls(
            input_bytes=float(profile.input_bytes),
            flops=np.array([b.flops for b in blocks], dtype=float),
            param_bytes=np.array([b.param_bytes for b in blocks], dtype=float),
            activation_bytes=np.array([b.activation_bytes for b in blocks], dtype=float),
            cut_bytes=np.array([profile.input_bytes] + [b.cut_bytes for b in blocks], float),
        )


def task_blocks(
    frame: FrameDemand, data_bytes: float, config: SystemConfig, cycles_per_bit: float = 0.0
) -> TaskBlocks:
    """Scale a per-frame profile to a task of `data_bytes` input bytes.

    A task of `data_bytes` is `data_bytes / input_bytes` frames' worth of work: FLOPs,
    activations and cut tensors scale with it, the weights do not. With Table II's units
    (`compute_units="cycles_per_bit"`) the task needs `cycles_per_bit` per input bit, spread
    over the blocks in proportion to their FLOPs.
    """
    frames = data_bytes / frame.input_bytes
    if config.compute_units == "cycles_per_bit":
        cycles = cycles_per_bit * 8.0 * data_bytes * frame.flops / frame.flops.sum()
    else:
        cycles = frame.flops * config.cycles_per_flop * frames
    memory = frame.param_bytes + frame.activation_bytes * frames
    return TaskBlocks(
        cum_cycles=np.concatenate([[0.0], np.cumsum(cycles)]),
        cum_memory=np.concatenate([[0.0], np.cumsum(memory)]),
        cut_bits=8.0 * frame.cut_bytes * frames,
    )


@dataclass(frozen=True)
class DecisionState:
    """Everything one decision depends on (index 0 is the leader)."""

    task: TaskBlocks
    deadline_s: float
    """tau_max of the task (C7, u2)."""
    compute_hz: Array
    """(N,) f_n."""
    backlog_s: Array
    """(N,) work queued on each UAV: a subtask reaching it waits this long (t_await, Eq. 9)."""
    free_memory_bytes: Array
    """(N,) m_n^threshold left for this task (C3)."""
    energy_left_j: Array
    """(N,) e_n^threshold - e_n after this cycle's flight (C4)."""
    return_energy_j: Array
    """(N,) e^rendez: energy to fly home from where the cycle ends (C5)."""
    battery_j: Array
    """(N,) full battery; u3 compares remaining energy as fractions of it."""
    rate_bps: Array
    """(N, N) r between every pair (Eq. 5); the diagonal is unused."""
    tx_power_w: Array
    """(N,) P_n."""
    energy_efficiency: float
    weights: UtilityWeights = field(default_factory=UtilityWeights)

    @property
    def n_uavs(self) -> int:
        return len(self.compute_hz)

    @property
    def n_blocks(self) -> int:
        return self.task.n_blocks

    def u3_base(self) -> tuple[Array, float]:
        """Remaining-energy fractions before the decision and their mean (u3's reference)."""
        return self._u3_base

    @functools.cached_property
    def _u3_base(self) -> tuple[Array, float]:
        x = self.energy_left_j / self.battery_j
        return x, float(np.mean(x))

    @functools.cached_property
    def u3_before(self) -> float:
        """u3 (Eq. 22) before the decision: every `terminal_constant`'s share of it."""
        return sm.u3_balance(*self.u3_base())


@dataclass(frozen=True)
class StageTerms:
    """What the paper charges to stages (u, a, b, v), one entry per index broadcast."""

    time_s: Array
    """t_await + t_comp + t_trans: C7's left side and the stage's share of the AoI."""
    energy_j: Array
    """e_comp + e_trans of UAV u: its u1 (Eq. 20)."""
    busy_s: Array
    """t_comp alone: what the stage adds to u's backlog."""
    memory_bytes: Array
    feasible: NDArray[np.bool_]
    """C3, C4, C5 and C7 hold, and (u, a, b, v) is a stage at all."""
    value: Array
    """[channel, ...]: the stage's additive share of U, channel 1 with its AoI term
    -epsilon*beta*time (a completed task pays its AoI, an incomplete one tau_max: Eq. 21)."""


Index = NDArray[np.intp]


def stage_terms(state: DecisionState, u: Index, a: Index, b: Index, v: Index) -> StageTerms:
    """Score stages: UAV u runs blocks (a, b] and sends the cut-b tensor to v.

    u, a, b, v are integer arrays that broadcast together: the oracle passes every
    combination at once, the environment the few stages of one assignment. v = u means
    nothing to send (the leader keeping its own result); (LEADER, 0, 0, v) is the leader
    forwarding the raw data.
    """
    t = state.task
    w = state.weights
    runs = b > a
    cycles = np.where(runs, t.cum_cycles[b] - t.cum_cycles[a], 0.0)
    memory = np.where(runs, t.cum_memory[b] - t.cum_memory[a], 0.0)
    f = state.compute_hz[u]
    comp = cycles / f  # Eq. 11
    wait = np.where(runs, state.backlog_s[u], 0.0)  # Eq. 9
    rate = np.where(u == v, np.inf, state.rate_bps[u, v])
    trans = sm.transmission_latency(t.cut_bits[b], rate)  # Eq. 10
    time = wait + comp + trans
    energy = sm.computation_energy(state.energy_efficiency, f, cycles[..., None]) + (
        sm.transmission_energy(state.tx_power_w[u], trans)
    )
    battery = state.battery_j[u]
    x, mean = state.u3_base()
    x_u = x[u]
    u3_delta = (x_u - energy / battery - mean) ** 2 - (x_u - mean) ** 2
    left = state.energy_left_j[u]
    is_stage = (runs | ((u == LEADER) & (b == 0) & (v != LEADER))) & ((u != LEADER) | (a == 0))
    feasible = (
        is_stage
        & sm.c7_deadline(wait, trans, comp, state.deadline_s)
        & sm.c3_memory(memory, state.free_memory_bytes[u])
        & sm.c4_energy(energy, 0.0, 0.0, left)
        & sm.c5_return(state.return_energy_j[u], left, energy)
    )
    base = w.delta * energy + w.theta * u3_delta
    value = np.stack([base, base - w.epsilon * w.beta * time])
    value = np.where(feasible, value, -np.inf)
    return StageTerms(time, energy, comp, memory, feasible, value)


@dataclass(frozen=True)
class StageTable:
    """`stage_terms` of every (u, a, b, v) of one decision, arrays indexed [u, a, b, v]."""

    state: DecisionState
    terms: StageTerms

    @classmethod
    def build(cls, state: DecisionState) -> StageTable:
        n, n_cuts = state.n_uavs, state.n_blocks + 1
        u, a, b, v = np.ix_(np.arange(n), np.arange(n_cuts), np.arange(n_cuts), np.arange(n))
        t = stage_terms(state, u, a, b, v)
        shape = (n, n_cuts, n_cuts, n)
        return cls(state, StageTerms(
            np.broadcast_to(t.time_s, shape),
            np.broadcast_to(t.energy_j, shape),
            np.broadcast_to(t.busy_s, shape),
            np.broadcast_to(t.memory_bytes, shape),
            np.broadcast_to(t.feasible, shape),
            np.broadcast_to(t.value, (2, *shape)),
        ))

    @property
    def feasible(self) -> NDArray[np.bool_]:
        return self.terms.feasible

    def along(self, path: list[tuple[int, int, int, int]]) -> StageTerms:
        """The terms of the stages of `path`, looked up rather than recomputed."""
        index = tuple(np.array(x, dtype=np.intp) for x in zip(*path, strict=True))
        with_channel: tuple[slice | NDArray[np.intp], ...] = (slice(None), *index)
        t = self.terms
        return StageTerms(
            t.time_s[index],
            t.energy_j[index],
            t.busy_s[index],
            t.memory_bytes[index],
            t.feasible[index],
            t.value[with_channel],
        )

    @property
    def value(self) -> Array:
        return self.terms.value


@dataclass(frozen=True)
class Outcome:
    """What an assignment achieves once the constraints have cut it short where they bind."""

    executed: Assignment
    """The longest prefix of the requested pipeline whose stages all satisfy C3-C7."""
    utility: float
    """U (Eq. 19)."""
    u1: float
    u2: float
    u3: float
    aoi_s: float
    completed: bool
    """All L blocks ran within the constraints (the first case of Eq. 21)."""
    energy_j: Array
    """(N,) computation + transmission energy each UAV spent (u1 per UAV)."""
    busy_s: Array
    """(N,) computation time each UAV took on (it joins the UAV's backlog)."""
    memory_bytes: Array
    """(N,) memory each UAV holds for its stage."""


def stage_path(assignment: Assignment) -> list[tuple[int, int, int, int]]:
    """The (u, a, b, v) stages an assignment runs, the leader's raw send included."""
    stages = list(assignment.stages)
    path: list[tuple[int, int, int, int]] = []
    if stages and stages[0][0] != LEADER:
        path.append((LEADER, 0, 0, stages[0][0]))
    for k, (u, a, b) in enumerate(stages):
        v = stages[k + 1][0] if k + 1 < len(stages) else LEADER
        path.append((u, a, b, v))
    return path


def terminal_constant(state: DecisionState, l_completed: int) -> float:
    """The part of U no stage carries: theta u3 before the decision and epsilon u2 without
    its AoI term (alpha for a completed task, gamma l_completed - beta tau_max otherwise)."""
    w = state.weights
    if l_completed == state.n_blocks:
        u2_fixed = w.alpha
    else:
        u2_fixed = w.gamma * l_completed - w.beta * state.deadline_s
    return w.theta * state.u3_before + w.epsilon * u2_fixed


def path_terms(state: DecisionState, path: list[tuple[int, int, int, int]]) -> StageTerms:
    """`stage_terms` of the stages of one path (what the environment evaluates)."""
    u, a, b, v = (
        (np.array(x, dtype=int) for x in zip(*path, strict=True))
        if path
        else (np.zeros(0, dtype=int),) * 4
    )
    return stage_terms(state, u, a, b, v)


def _take(terms: StageTerms, index: Index) -> StageTerms:
    return StageTerms(
        terms.time_s[index],
        terms.energy_j[index],
        terms.busy_s[index],
        terms.memory_bytes[index],
        terms.feasible[index],
        terms.value[:, index],
    )


def path_utility(state: DecisionState, terms: StageTerms, l_completed: int) -> float:
    """U (Eq. 19) of a feasible path: the sum the oracle's dynamic programme maximises,
    added in the same order so both give the same float."""
    total = 0.0
    for x in terms.value[int(l_completed == state.n_blocks)]:
        total += float(x)
    return total + terminal_constant(state, l_completed)


def _per_uav(us: Index, weights: Array, n: int) -> Array:
    """Each UAV's sum of `weights` over the stages it runs (float64, as the weights)."""
    # numpy's stubs type every bincount as intp; with float weights it returns float64.
    return np.bincount(us, weights=weights, minlength=n)  # type: ignore[return-value]


def execute(state: DecisionState, assignment: Assignment) -> Outcome:
    """Run `assignment` under the constraints: the first stage that breaks one stops the
    pipeline, and the stage before it returns its result to the leader instead.

    Every stage is scored once both ways (handing on, and returning home) in one call, and
    the longest prefix that works is kept.
    """
    stages = assignment.stages
    k = len(stages)
    raw = [(LEADER, 0, 0, stages[0][0])] if k and stages[0][0] != LEADER else []
    onward = [(u, a, b, stages[i + 1][0]) for i, (u, a, b) in enumerate(stages[:-1])]
    home = [(u, a, b, LEADER) for u, a, b in stages]
    both = path_terms(state, raw + onward + home)
    ok = both.feasible
    ok_raw = bool(ok[: len(raw)].all())
    ok_onward = np.cumprod(np.concatenate([[ok_raw], ok[len(raw) : len(raw) + k - 1]]))
    ok_home = ok[len(raw) + k - 1 :]
    works = np.flatnonzero(ok_onward.astype(bool) & ok_home) if k else np.zeros(0, dtype=int)
    n_ok = int(works[-1]) + 1 if works.size else 0
    executed = assignment.prefix(n_ok)
    pick = (
        list(range(len(raw)))
        + [len(raw) + i for i in range(n_ok - 1)]
        + [len(raw) + k - 1 + n_ok - 1]
        if n_ok
        else []
    )
    terms = _take(both, np.array(pick, dtype=int))
    path = [(raw + onward + home)[i] for i in pick]
    w = state.weights
    n = state.n_uavs
    us = np.array([st[0] for st in path], dtype=int)
    energy = _per_uav(us, terms.energy_j, n)
    busy = _per_uav(us, terms.busy_s, n)
    memory = _per_uav(us, terms.memory_bytes, n)
    aoi_s = float(np.sum(terms.time_s))
    l_completed = executed.l_completed
    completed = l_completed == state.n_blocks
    eta = float(sm.completion_rate(l_completed, state.n_blocks))
    u1 = float(energy.sum())
    u2 = sm.u2_completion(completed, eta, aoi_s, l_completed, state.deadline_s, w)
    x, mean = state.u3_base()
    u3 = sm.u3_balance(x - energy / state.battery_j, mean)
    return Outcome(
        executed=executed,
        utility=path_utility(state, terms, l_completed),
        u1=u1,
        u2=u2,
        u3=u3,
        aoi_s=aoi_s,
        completed=completed,
        energy_j=energy,
        busy_s=busy,
        memory_bytes=memory,
    )
