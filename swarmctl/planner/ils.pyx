# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True
# cython: initializedcheck=False
"""The refinement's kernel, compiled: a tour, its moves, local search and kicks.

F is an asymmetric TSP (see `fitness`), so a move that reverses a segment changes more than its
new edges: the segment is flown the other way round, and each of its legs now carries the
processing time of its other end. A prefix sum along the tour of what each leg would cost more
flown backwards (`asym`) makes any reversal O(1) to re-cost. Or-3opt (two neighbouring segments
trade places) needs no reversal, so it is the move asymmetric tours need most; at the same cuts
the segments may also trade places reversed. Or-opt is its cheap special case of 1-3 targets.
Candidate moves come from each target's nearest neighbours, and only targets next to a change
are looked at again ("don't look" bits), so a pass over a tour of W targets costs
O(W * neighbours) rather than O(W^2).

Iterated local search: a double-bridge kick (three consecutive segments re-ordered, a 4-change
that no single move of the local search undoes; now and then a segment is reversed too), local
search around it, and the kick is kept only if F drops. On large tours the kicked segments are
short, so that the kick stays local. The kicks draw from a SplitMix64 stream seeded per tour,
so a run is fixed by its seed.

Compiled ahead of time (Cython, at install): the search is a Py_ssize_t run of single-entry reads,
which Python made 20-25 times slower (docs/planner.md).
"""

cimport cython
from libc.stdint cimport uint64_t
from libc.string cimport memcpy, memmove

import numpy as np

cdef double EPS = 1e-9
"""Smallest F decrease taken as an improvement (guards against float round-off cycles)."""
cdef Py_ssize_t KICK_SPAN = 50
"""Longest segment of a kick once W > 4 * KICK_SPAN; smaller tours are kicked anywhere."""
cdef double KICK_FLIP = 0.25
"""Chance that a kicked segment is also flown backwards (helps W >= 100, docs/planner.md)."""
cdef Py_ssize_t OR3_NEIGHBOURS = 8
"""Candidates for the second new edge of an Or-3opt move (the first uses the full list)."""


@cython.final
cdef class Tour:
    """A closed tour [origin, targets..., origin] on an arc-cost matrix, with its F."""

    cdef double[:, ::1] c
    cdef Py_ssize_t[::1] t, pos, saved, tmp, queue
    cdef double[::1] asym
    """asym[m] - asym[l]: what legs l..m-1 cost more flown backwards. Only differences are
    read, so a move may shift either side of its window (`reindex`)."""
    cdef char[::1] queued
    cdef Py_ssize_t[:, ::1] nbrs
    cdef Py_ssize_t touched[8]
    cdef readonly double cost
    cdef double marked
    cdef Py_ssize_t lo, hi
    """The window of positions changed since `mark`: all that `undo` has to restore."""
    cdef uint64_t rng

    def __init__(self, costs, order, neighbours, uint64_t seed=0):
        """`costs` (n, n) float64, `order` the targets 1..n-1, `neighbours` (n, K) int64:
        each node's nearest targets, nearest first."""
        cdef Py_ssize_t m, w = len(order)
        # Bounds are not checked inside the kernel, so the shapes are here.
        n = np.shape(costs)[0]
        if np.shape(costs) != (n, n) or sorted(order) != list(range(1, n)):
            raise ValueError("order must be a permutation of 1..n-1 for an (n, n) cost matrix")
        if np.ndim(neighbours) != 2 or len(neighbours) != n or (
                np.size(neighbours) and not 1 <= np.min(neighbours) <= np.max(neighbours) < n):
            raise ValueError("neighbours must be (n, K) target numbers 1..n-1")
        self.c = np.ascontiguousarray(costs, dtype=np.float64)
        self.t = np.concatenate([[0], np.asarray(order, dtype=np.intp), [0]]).astype(np.intp)
        self.pos = np.zeros(n, dtype=np.intp)
        self.saved = np.array(self.t)
        self.tmp = np.zeros(w + 2, dtype=np.intp)
        self.queue = np.zeros(n + 1, dtype=np.intp)
        self.queued = np.zeros(n, dtype=np.int8)
        self.nbrs = np.ascontiguousarray(neighbours, dtype=np.intp)
        self.asym = np.zeros(w + 2)
        self.rng = seed
        self.cost = 0.0
        for m in range(w + 1):
            self.cost += self.c[self.t[m], self.t[m + 1]]
        self.lo, self.hi = 1, w
        self.reindex(1, w)

    @property
    def nodes(self):
        """The closed tour as a list of nodes, origin first and last."""
        return list(self.t)

    @property
    def positions(self):
        """Each node's position in `nodes` (the origin's is 0)."""
        return list(self.pos)

    # --- random stream ----------------------------------------------------------------------

    cdef inline double unit(self) noexcept nogil:
        """The next number in [0, 1) of the SplitMix64 stream."""
        self.rng += 0x9E3779B97F4A7C15ULL
        cdef uint64_t z = self.rng
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL
        z = z ^ (z >> 31)
        return <double>(z >> 11) * (1.0 / 9007199254740992.0)

    cdef inline Py_ssize_t randint(self, Py_ssize_t low, Py_ssize_t high) noexcept nogil:
        """Uniform in low..high, both included."""
        return low + <Py_ssize_t>(self.unit() * (high - low + 1))

    # --- bookkeeping ------------------------------------------------------------------------

    cdef void reindex(self, Py_ssize_t lo, Py_ssize_t hi) noexcept nogil:
        """Refresh positions lo..hi and the prefix sums after positions lo..hi changed.

        Legs outside the window are unchanged, so the prefix sums on one side of it only move
        by a constant: the shorter side is shifted.
        """
        cdef Py_ssize_t p, m, u, v, n = self.asym.shape[0]
        cdef double acc, old, shift
        if lo < self.lo:
            self.lo = lo
        if hi > self.hi:
            self.hi = hi
        for p in range(lo, hi + 1):
            self.pos[self.t[p]] = p
        old = self.asym[hi + 1]
        acc = self.asym[lo - 1]
        for m in range(lo - 1, hi + 1):
            u, v = self.t[m], self.t[m + 1]
            acc += self.c[v, u] - self.c[u, v]
            self.asym[m + 1] = acc
        shift = self.asym[hi + 1] - old
        if shift == 0.0:
            return
        if hi + 2 <= n - hi - 2:
            for m in range(hi + 2):
                self.asym[m] -= shift
        else:
            for m in range(hi + 2, n):
                self.asym[m] += shift

    cdef inline void reverse(self, Py_ssize_t lo, Py_ssize_t hi) noexcept nogil:
        """Reverse t[lo..hi] in place."""
        cdef Py_ssize_t x
        while lo < hi:
            x = self.t[lo]
            self.t[lo] = self.t[hi]
            self.t[hi] = x
            lo += 1
            hi -= 1

    # --- moves ------------------------------------------------------------------------------

    cpdef double two_opt_delta(self, Py_ssize_t i, Py_ssize_t j) noexcept:
        """Change of F when positions i+1..j are reversed (0 <= i, i+2 <= j <= W)."""
        cdef Py_ssize_t a = self.t[i], b = self.t[i + 1], x = self.t[j], y = self.t[j + 1]
        return (self.c[a, x] + self.c[b, y] - self.c[a, b] - self.c[x, y]
                + self.asym[j] - self.asym[i + 1])

    cpdef int two_opt(self, Py_ssize_t i, Py_ssize_t j) noexcept:
        """Reverse positions i+1..j; the 4 targets next to the change go to `touched`."""
        self.cost += self.two_opt_delta(i, j)
        self.reverse(i + 1, j)
        self.reindex(i + 1, j)
        self.touched[0], self.touched[1] = self.t[i], self.t[i + 1]
        self.touched[2], self.touched[3] = self.t[j], self.t[j + 1]
        return 4

    cpdef double or_opt_delta(self, Py_ssize_t s, Py_ssize_t e, Py_ssize_t g) noexcept:
        """Change of F when positions s..e move, unreversed, between positions g and g+1."""
        cdef Py_ssize_t ps = self.t[s - 1], fs = self.t[s], fe = self.t[e], ne = self.t[e + 1]
        cdef Py_ssize_t fg = self.t[g], ng = self.t[g + 1]
        return (self.c[ps, ne] - self.c[ps, fs] - self.c[fe, ne] + self.c[fg, fs]
                + self.c[fe, ng] - self.c[fg, ng])

    cpdef int or_opt(self, Py_ssize_t s, Py_ssize_t e, Py_ssize_t g) noexcept:
        """Move positions s..e between g and g+1; the 6 targets at the cuts go to `touched`."""
        cdef Py_ssize_t size = e - s + 1
        cdef Py_ssize_t *t = &self.t[0]
        self.cost += self.or_opt_delta(s, e, g)
        self.touched[0], self.touched[1], self.touched[2] = t[s - 1], t[s], t[e]
        self.touched[3], self.touched[4], self.touched[5] = t[e + 1], t[g], t[g + 1]
        memcpy(&self.tmp[0], t + s, size * sizeof(Py_ssize_t))
        if g > e:
            memmove(t + s, t + e + 1, (g - e) * sizeof(Py_ssize_t))
            memcpy(t + g - size + 1, &self.tmp[0], size * sizeof(Py_ssize_t))
            self.reindex(s, g)
        else:
            memcpy(&self.tmp[size], t + g + 1, (s - g - 1) * sizeof(Py_ssize_t))
            memcpy(t + g + 1, &self.tmp[0], (e - g) * sizeof(Py_ssize_t))
            self.reindex(g + 1, e)
        return 6

    cpdef double swap_delta(self, Py_ssize_t i, Py_ssize_t j, Py_ssize_t k,
                            bint flip_b=False, bint flip_c=False) noexcept:
        """Change of F when B = positions i+1..j and C = j+1..k trade places, either of them
        flown backwards if flipped (0 <= i < j < k <= W)."""
        cdef Py_ssize_t x1 = self.t[i], y1 = self.t[i + 1], x2 = self.t[j], y2 = self.t[j + 1]
        cdef Py_ssize_t x3 = self.t[k], y3 = self.t[k + 1]
        cdef Py_ssize_t c_in = x3 if flip_c else y2, c_out = y2 if flip_c else x3
        cdef Py_ssize_t b_in = x2 if flip_b else y1, b_out = y1 if flip_b else x2
        cdef double delta = (self.c[x1, c_in] + self.c[c_out, b_in] + self.c[b_out, y3]
                             - self.c[x1, y1] - self.c[x2, y2] - self.c[x3, y3])
        if flip_b:
            delta += self.asym[j] - self.asym[i + 1]
        if flip_c:
            delta += self.asym[k] - self.asym[j + 1]
        return delta

    cpdef int swap(self, Py_ssize_t i, Py_ssize_t j, Py_ssize_t k,
                   bint flip_b=False, bint flip_c=False) noexcept:
        """B and C trade places as in `swap_delta`; the 6 targets at the cuts go to `touched`."""
        cdef Py_ssize_t size_b = j - i, size_c = k - j
        cdef Py_ssize_t *t = &self.t[0]
        self.cost += self.swap_delta(i, j, k, flip_b, flip_c)
        self.touched[0], self.touched[1], self.touched[2] = t[i], t[i + 1], t[j]
        self.touched[3], self.touched[4], self.touched[5] = t[j + 1], t[k], t[k + 1]
        memcpy(&self.tmp[0], t + i + 1, size_b * sizeof(Py_ssize_t))
        memmove(t + i + 1, t + j + 1, size_c * sizeof(Py_ssize_t))
        memcpy(t + i + 1 + size_c, &self.tmp[0], size_b * sizeof(Py_ssize_t))
        if flip_c:
            self.reverse(i + 1, i + size_c)
        if flip_b:
            self.reverse(i + 1 + size_c, k)
        self.reindex(i + 1, k)
        return 6

    cdef int or3_opt(self, Py_ssize_t a, Py_ssize_t b) noexcept:
        """The first improving Or-3opt move with new edges a -> b and e -> succ(a).

        The three removed edges leave a, pred(b) and some e; the move is valid when they come
        in that cyclic order along the tour, and the third new edge pred(b) -> succ(e) closes
        it. e is drawn from the neighbours of succ(a), and only while the gain so far stays
        positive (the Lin-Kernighan rule). At the same three cuts the segments may also trade
        places flown backwards (the 3-opt moves that reverse), which costs little to check.
        """
        cdef Py_ssize_t p = self.pos[a], q = self.pos[b] - 1, r, i, j, k, n, flips
        cdef Py_ssize_t s, pb, e
        cdef double gain
        if q == p:
            return 0
        s, pb = self.t[p + 1], self.t[q]
        gain = self.c[a, s] - self.c[a, b] + self.c[pb, b]
        for n in range(min(OR3_NEIGHBOURS, self.nbrs.shape[1])):
            e = self.nbrs[s, n]
            if self.c[e, s] >= gain:
                continue
            r = self.pos[e]
            if not (p < q < r or q < r < p or r < p < q):
                continue
            i, k = min(p, q, r), max(p, q, r)
            j = p + q + r - i - k
            for flips in range(4):
                if self.swap_delta(i, j, k, flips & 1, flips & 2) < -EPS:
                    return self.swap(i, j, k, flips & 1, flips & 2)
        return 0

    cdef int improve(self, Py_ssize_t a) noexcept:
        """Apply the first improving move around target `a`; return how many targets it
        touched (in `touched`), 0 when there is none.

        Every move tried adds an edge between `a` and a neighbour b, and b is skipped unless
        that edge is cheaper than an edge at `a` now (the usual neighbour-list rule). Or-opt
        moves a segment of 1-3 targets that starts at `a` to just after b, or one that ends
        at `a` to just before b; Or-3opt, the most expensive, comes last.
        """
        cdef Py_ssize_t last = self.t.shape[0] - 2, p = self.pos[a], q, n, side, i, j
        cdef Py_ssize_t length, s, e, g
        cdef Py_ssize_t b
        cdef double into_a = self.c[self.t[p - 1], a], out_of_a = self.c[a, self.t[p + 1]]
        cdef double limit = into_a if into_a > out_of_a else out_of_a, ab, ba
        cdef int moved
        for n in range(self.nbrs.shape[1]):
            b = self.nbrs[a, n]
            ab, ba = self.c[a, b], self.c[b, a]
            if ab >= limit and ba >= limit:
                continue
            q = self.pos[b]
            # 2-opt: (p, q) and (p - 1, q - 1) add a -> b; (q, p) and (q - 1, p - 1) add b -> a.
            for side in range(4):
                if (ab if side < 2 else ba) >= limit:
                    continue
                if side < 2:
                    i, j = p, q
                else:
                    i, j = q, p
                if side & 1:
                    i -= 1
                    j -= 1
                if i >= 0 and i + 2 <= j <= last and self.two_opt_delta(i, j) < -EPS:
                    return self.two_opt(i, j)
            for length in range(1, 4):
                if ba < into_a:
                    s, e, g = p, p + length - 1, q
                    if e <= last and (g > e or g < s - 1) and self.or_opt_delta(s, e, g) < -EPS:
                        return self.or_opt(s, e, g)
                if ab < out_of_a:
                    s, e, g = p - length + 1, p, q - 1
                    if s >= 1 and (g > e or g < s - 1) and self.or_opt_delta(s, e, g) < -EPS:
                        return self.or_opt(s, e, g)
            if ab < out_of_a:
                moved = self.or3_opt(a, b)
                if moved:
                    return moved
        return 0

    # --- search -----------------------------------------------------------------------------

    cdef void push(self, Py_ssize_t x, Py_ssize_t *tail) noexcept:
        if x != 0 and not self.queued[x]:
            self.queued[x] = 1
            self.queue[tail[0]] = x
            tail[0] = (tail[0] + 1) % self.queue.shape[0]

    cdef void search(self, Py_ssize_t tail) noexcept:
        """Improve until no move around a queued target helps (queue[0:tail] to start)."""
        cdef Py_ssize_t head = 0, size = self.queue.shape[0], m
        cdef Py_ssize_t a
        cdef int moved
        while head != tail:
            a = self.queue[head]
            head = (head + 1) % size
            self.queued[a] = 0
            moved = self.improve(a)
            if moved:
                self.push(a, &tail)
                for m in range(moved):
                    self.push(self.touched[m], &tail)

    def local_search(self):
        """Descend from the whole tour: every target is looked at once, then what changed."""
        cdef Py_ssize_t tail = 0, m
        for m in range(1, self.t.shape[0] - 1):
            self.push(self.t[m], &tail)
        self.search(tail)

    cpdef list double_bridge(self):
        """Kick: consecutive segments B C D become D C B (a 4-change); each is flown backwards
        with probability KICK_FLIP. Returns the 8 targets next to the cuts."""
        cdef Py_ssize_t w = self.t.shape[0] - 2, l1, l2, l3, lo, hi, size = 0
        cdef Py_ssize_t cuts[4]
        cdef Py_ssize_t seg, m, drawn = 0, x
        cdef Py_ssize_t last
        cdef double delta = 0.0
        cdef Py_ssize_t *t = &self.t[0]
        if w > 4 * KICK_SPAN:
            l1 = self.randint(1, KICK_SPAN)
            l2 = self.randint(1, KICK_SPAN)
            l3 = self.randint(1, KICK_SPAN)
            cuts[0] = self.randint(1, w + 1 - l1 - l2 - l3)
            cuts[1] = cuts[0] + l1
            cuts[2] = cuts[1] + l2
            cuts[3] = cuts[2] + l3
        else:
            while drawn < 4:
                x = self.randint(1, w + 1)
                for m in range(drawn):
                    if cuts[m] == x:
                        break
                else:
                    cuts[drawn] = x
                    drawn += 1
            sort4(cuts)
        for m in range(4):
            self.touched[2 * m], self.touched[2 * m + 1] = t[cuts[m] - 1], t[cuts[m]]
        last = t[cuts[0] - 1]
        for seg in range(3):
            lo, hi = cuts[2 - seg], cuts[3 - seg]
            memcpy(&self.tmp[size], t + lo, (hi - lo) * sizeof(Py_ssize_t))
            if self.unit() < KICK_FLIP:
                reverse_block(&self.tmp[size], hi - lo)
                delta += self.asym[hi - 1] - self.asym[lo]
            delta += self.c[last, self.tmp[size]]
            size += hi - lo
            last = self.tmp[size - 1]
        delta += self.c[last, t[cuts[3]]]
        for m in range(0, 8, 2):
            delta -= self.c[self.touched[m], self.touched[m + 1]]
        self.cost += delta
        memcpy(t + cuts[0], &self.tmp[0], size * sizeof(Py_ssize_t))
        self.reindex(cuts[0], cuts[3] - 1)
        return [self.touched[m] for m in range(8)]

    cpdef void mark(self):
        """Start a trial that `undo` can take back."""
        self.lo, self.hi, self.marked = self.t.shape[0], 0, self.cost
        self.saved[:] = self.t

    cpdef void undo(self):
        """Back to the tour at the last `mark`."""
        cdef Py_ssize_t lo = self.lo, hi = self.hi
        self.cost = self.marked
        if lo <= hi:
            self.t[lo : hi + 1] = self.saved[lo : hi + 1]
            self.reindex(lo, hi)

    def kick(self, Py_ssize_t kicks):
        """`kicks` rounds of iterated local search, each kept only if it lowers F."""
        cdef Py_ssize_t done
        cdef Py_ssize_t m, tail
        for done in range(kicks):
            self.mark()
            self.double_bridge()
            tail = 0
            for m in range(8):
                self.push(self.touched[m], &tail)
            self.search(tail)
            if self.cost > self.marked - EPS:
                self.undo()


cdef inline void reverse_block(Py_ssize_t *block, Py_ssize_t size) noexcept nogil:
    cdef Py_ssize_t lo = 0, hi = size - 1
    cdef Py_ssize_t x
    while lo < hi:
        x = block[lo]
        block[lo] = block[hi]
        block[hi] = x
        lo += 1
        hi -= 1


cdef inline void sort4(Py_ssize_t *v) noexcept nogil:
    cdef Py_ssize_t i, j, x
    for i in range(1, 4):
        x = v[i]
        j = i - 1
        while j >= 0 and v[j] > x:
            v[j + 1] = v[j]
            j -= 1
        v[j + 1] = x
