# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True
# cython: initializedcheck=False
"""The decision path's two costly parts, compiled: stage terms and the look-ahead.

`stage_terms` (policies.env.decision) scores stages with numpy over broadcast index arrays;
a decision asks it for two fixed shapes, every stage sent home (UAV v against every cut pair
b < c) and every move of one step (the holder's stage from its cut to every b, handed to
every v). At N = 32 those and the look-ahead's reductions over them were most of a
decision's time, in numpy calls on small arrays (docs/learning.md, "Sixth round"). This
module computes the same equations, in the same order of operations, one stage at a time:
`tests/test_stage_kernel.py` holds it to `stage_terms` and to the numpy look-ahead.
"""

cimport cython
from libc.math cimport INFINITY, pow

import numpy as np

cdef long LEADER = 0
cdef double SQUARED = 2.0
"""pow()'s exponent, a variable: with a constant 2.0 the C compiler turns pow into x * x."""


@cython.final
cdef class StageModel:
    """One decision's inputs to the stage equations, as contiguous arrays."""

    cdef double[::1] cum_cycles, cum_memory, cut_bits
    cdef double[::1] hz, backlog, tx, battery, x, left, free_memory, rendez
    cdef double[:, ::1] rate
    cdef double mean, deadline, eff, delta, theta, eps_beta
    cdef Py_ssize_t n, n_blocks

    def __init__(self, state):
        """`state`: a `policies.env.decision.DecisionState`."""
        task, w = state.task, state.weights
        x, mean = state.u3_base()

        def vec(a):
            return np.ascontiguousarray(a, dtype=np.float64)

        self.cum_cycles, self.cum_memory = vec(task.cum_cycles), vec(task.cum_memory)
        self.cut_bits = vec(task.cut_bits)
        self.hz, self.backlog, self.tx = vec(state.compute_hz), vec(state.backlog_s), vec(
            state.tx_power_w)
        self.battery, self.x, self.left = vec(state.battery_j), vec(x), vec(state.energy_left_j)
        self.free_memory, self.rendez = vec(state.free_memory_bytes), vec(state.return_energy_j)
        self.rate = np.ascontiguousarray(state.rate_bps, dtype=np.float64)
        self.mean, self.deadline = float(mean), float(state.deadline_s)
        self.eff, self.delta, self.theta = float(state.energy_efficiency), float(w.delta), float(
            w.theta)
        self.eps_beta = float(w.epsilon) * float(w.beta)
        self.n, self.n_blocks = len(self.hz), int(task.n_blocks)
        # Indices are not checked inside the kernel, so every shape is checked here.
        n, n_cuts = self.n, self.n_blocks + 1
        per_uav = [self.backlog.shape[0], self.tx.shape[0], self.battery.shape[0],
                   self.x.shape[0], self.left.shape[0], self.free_memory.shape[0],
                   self.rendez.shape[0], self.rate.shape[0], self.rate.shape[1]]
        per_cut = [self.cum_memory.shape[0], self.cut_bits.shape[0]]
        if any(size != n for size in per_uav) or any(size != n_cuts for size in per_cut):
            raise ValueError(f"a decision state for {n} UAVs and {n_cuts - 1} blocks has "
                             "arrays of other sizes")

    cdef bint stage(self, long u, long a, long b, long v, double *value,
                    bint one_holder) noexcept nogil:
        """Stage (u, a, b, v) as `stage_terms` scores it: whether it is feasible, and its value
        in both channels in value[0], value[1] (-inf when it is not). `one_holder`: u is one
        UAV for the whole call, where `stage_terms` squares x_u - mean as a numpy scalar, by
        pow(), which can differ from x * x in the last bit; so does this."""
        cdef bint runs = b > a
        cdef double cycles = self.cum_cycles[b] - self.cum_cycles[a] if runs else 0.0
        cdef double memory = self.cum_memory[b] - self.cum_memory[a] if runs else 0.0
        cdef double f = self.hz[u]
        cdef double comp = cycles / f
        cdef double wait = self.backlog[u] if runs else 0.0
        cdef double rate = INFINITY if u == v else self.rate[u, v]
        cdef double bits = self.cut_bits[b]
        cdef double trans = bits / rate if bits > 0 else 0.0
        cdef double time = wait + comp + trans
        cdef double energy = self.eff * f * f * cycles + self.tx[u] * trans
        cdef double x_u = self.x[u], left = self.left[u], u3_delta, base, d
        cdef bint is_stage = (runs or (u == LEADER and b == 0 and v != LEADER)) and (
            u != LEADER or a == 0)
        if not (is_stage and wait + trans + comp <= self.deadline
                and memory <= self.free_memory[u] and energy + 0.0 + 0.0 <= left
                and self.rendez[u] <= left - energy):
            value[0] = -INFINITY
            value[1] = -INFINITY
            return False
        d = x_u - energy / self.battery[u] - self.mean
        if one_holder:
            u3_delta = d * d - pow(x_u - self.mean, SQUARED)
        else:
            u3_delta = d * d - (x_u - self.mean) * (x_u - self.mean)
        base = self.delta * energy + self.theta * u3_delta
        value[0] = base
        value[1] = base - self.eps_beta * time
        return True

    def step_terms(self, long holder, long start):
        """The stages of one step, the holder running (start, b] and handing to v, for every
        cut b and UAV v: value (2, L+1, N) and feasible (L+1, N), as `stage_terms` gives them."""
        cdef Py_ssize_t n = self.n, n_cuts = self.n_blocks + 1, b, v
        if not (0 <= holder < n and 0 <= start < n_cuts):
            raise ValueError(f"no holder {holder} at cut {start} among {n} UAVs and "
                             f"{n_cuts - 1} blocks")
        value_arr = np.empty((2, n_cuts, n))
        feasible_arr = np.empty((n_cuts, n), dtype=np.bool_)
        cdef double[:, :, ::1] value = value_arr
        cdef cython.uchar[:, ::1] feasible = feasible_arr.view(np.uint8)
        cdef double out[2]
        for b in range(n_cuts):
            for v in range(n):
                feasible[b, v] = self.stage(holder, start, b, v, out, True)
                value[0, b, v] = out[0]
                value[1, b, v] = out[1]
        return value_arr, feasible_arr

    def lookahead(self, constants, double value_scale):
        """`policies.pipeline.lookahead`'s arrays, (rows, to_go, first_value, first_feasible);
        `constants`: the decision's terminal constants, (L+1,)."""
        cdef Py_ssize_t n = self.n, n_blocks = self.n_blocks, n_cuts = n_blocks + 1
        cdef Py_ssize_t v, b, c, d, ch, e, step
        cdef double[::1] k = np.ascontiguousarray(constants, dtype=np.float64)
        home_arr = np.empty((2, n, n_cuts, n_cuts))  # [channel, v, b, c], sent home
        cdef double[:, :, :, ::1] home = home_arr
        ok_arr = np.zeros((n, n_cuts, n_cuts), dtype=np.uint8)
        cdef cython.uchar[:, :, ::1] ok = ok_arr
        cdef double out[2]
        for v in range(n):
            for b in range(n_blocks):
                for c in range(b + 1, n_cuts):
                    ok[v, b, c] = self.stage(v, b, c, LEADER, out, False)
                    home[0, v, b, c] = out[0]
                    home[1, v, b, c] = out[1]
        rows_arr = np.zeros((n, 4, n_cuts), dtype=np.float32)
        cdef float[:, :, ::1] rows = rows_arr
        finishers_arr = np.zeros(n_cuts, dtype=np.intp)  # UAVs that can run (c, L] alone
        cdef Py_ssize_t[::1] finishers = finishers_arr
        for v in range(n):
            for b in range(n_blocks):
                if ok[v, b, n_blocks]:
                    rows[v, 0, b] = 1.0
                    rows[v, 1, b] = <float>(home[1, v, b, n_blocks] / value_scale)
                    finishers[b] += 1
        cdef long furthest
        cdef bint two
        for v in range(n):
            for b in range(n_blocks):
                furthest, two = 0, False
                for c in range(b + 1, n_cuts):
                    if ok[v, b, c]:
                        furthest = c
                        # another UAV than v finishes alone from c
                        if finishers[c] - (1 if rows[v, 0, c] else 0) > 0:
                            two = True
                rows[v, 2, b] = <float>(<double>furthest / n_blocks)
                rows[v, 3, b] = 1.0 if two else 0.0
        stop_arr = np.full((2, n_cuts), -np.inf)
        cdef double[:, ::1] stop = stop_arr
        for c in range(1, n_blocks):
            stop[0, c] = k[c]
        stop[1, n_blocks] = k[n_blocks]
        best_arr = np.full((2, n_cuts, n_cuts), -np.inf)  # [channel, b, c]: the best UAV
        cdef double[:, :, ::1] best = best_arr
        for ch in range(2):
            for v in range(n):
                for b in range(n_blocks):
                    for c in range(b + 1, n_cuts):
                        if home[ch, v, b, c] > best[ch, b, c]:
                            best[ch, b, c] = home[ch, v, b, c]
        # Estimate 0 stops after v's own stage; estimate 1 the relaxed chain (_chain_ends).
        ends_arr = np.empty((2, 2, n_cuts))
        cdef double[:, :, ::1] ends = ends_arr
        longer_arr = np.empty((2, n_cuts))
        cdef double[:, ::1] longer = longer_arr
        cdef double m, s
        cdef bint same
        ends[0, :, :] = stop
        ends[1, :, :] = stop
        for step in range(n - 1):
            same = True
            for ch in range(2):
                for c in range(n_cuts):
                    m = -INFINITY
                    for d in range(n_cuts):
                        s = best[ch, c, d] + ends[1, ch, d]
                        if s > m:
                            m = s
                    longer[ch, c] = stop[ch, c] if stop[ch, c] > m else m
                    if longer[ch, c] != ends[1, ch, c]:
                        same = False
            if same:
                break
            ends[1, :, :] = longer
        to_go_arr = np.full((2, 2, n, n_cuts), -np.inf)  # [estimate, channel, v, b]
        cdef double[:, :, :, ::1] to_go = to_go_arr
        for e in range(2):
            for ch in range(2):
                for v in range(n):
                    for b in range(n_blocks):
                        m = -INFINITY
                        for c in range(b + 1, n_cuts):
                            s = home[ch, v, b, c] + ends[e, ch, c]
                            if s > m:
                                m = s
                        to_go[e, ch, v, b] = m
        first_value, first_feasible = self.step_terms(LEADER, 0)
        return rows_arr.reshape(n, 4 * n_cuts), to_go_arr, first_value, first_feasible
