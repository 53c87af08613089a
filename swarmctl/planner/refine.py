"""Refinement on F: 2-opt, Or-opt and Or-3opt local search, then iterated local search.

F is an asymmetric TSP (see `fitness`), so a move that reverses a segment changes more than its
new edges: the segment is flown the other way round, and each of its legs now carries the
processing time of its other end. A prefix sum along the tour of what each leg would cost more
flown backwards makes any reversal O(1) to re-cost. Or-3opt (two neighbouring segments trade
places) needs no reversal, so it is the move asymmetric tours need most; at the same cuts the
segments may also trade places reversed. Or-opt is its cheap special case of 1-3 targets.
Candidate moves come from each target's nearest neighbours, and only targets next to a change
are looked at again ("don't look" bits), so a pass over a tour of W targets costs
O(W * neighbours) rather than O(W^2).

Iterated local search: a double-bridge kick (three consecutive segments re-ordered, a 4-change
that no single move of the local search undoes; now and then a segment is reversed too), local
search around it, and the kick is kept only if F drops. On large tours the kicked segments are
short, so that the kick stays local.
"""

from __future__ import annotations

import random
import time
from collections import deque

import numpy as np

EPS = 1e-9
"""Smallest F decrease taken as an improvement (guards against float round-off cycles)."""
KICK_SPAN = 50
"""Longest segment of a kick once W > 4 * KICK_SPAN; smaller tours are kicked anywhere."""
KICK_FLIP = 0.25
"""Chance that a kicked segment is also flown backwards (helps W >= 100, docs/planner.md)."""
FLIPS = ((False, False), (True, False), (False, True), (True, True))
"""Or-3opt reconnections tried at each set of cuts: pure first, then with reversals."""
OR3_NEIGHBOURS = 8
"""Candidates for the second new edge of an Or-3opt move (the first uses the full list)."""
SHORT_WINDOW = 24
"""Changed windows up to this many positions are re-summed in Python, longer ones in numpy."""


class _Tour:
    """A closed tour [origin, ..., origin] with positions, F and a prefix sum of asymmetry."""

    def __init__(self, costs: np.ndarray, nodes: list[int]):
        self.c = costs.tolist()
        self.flip = costs.T - costs
        """flip[u, v]: how much more the leg u -> v costs flown backwards."""
        self.t = nodes
        self.pos = [0] * len(nodes)
        self.cost = sum(self.c[u][v] for u, v in zip(nodes[:-1], nodes[1:], strict=True))
        self.asym = [0.0] * len(nodes)
        """asym[m] - asym[l]: sum of flip over legs l..m-1, so any reversal is re-costed in O(1).
        Only differences are used, so a move may shift either side of its window (`reindex`)."""
        self.lo, self.hi = 1, len(nodes) - 2
        """The window of positions changed since `mark`: all that `undo` has to restore."""
        self.reindex(1, len(nodes) - 2)

    def reindex(self, lo: int, hi: int) -> None:
        """Refresh positions lo..hi and the prefix sums after positions lo..hi changed.

        Legs outside the window are unchanged, so the prefix sums on one side of it only move
        by a constant: the shorter side is shifted. A list, not an array, because moves read
        single entries; short windows (most moves) are re-summed in plain Python.
        """
        t, pos, asym = self.t, self.pos, self.asym
        self.lo, self.hi = min(self.lo, lo), max(self.hi, hi)
        for p in range(lo, hi + 1):
            pos[t[p]] = p
        old = asym[hi + 1]
        if hi - lo < SHORT_WINDOW:
            c, acc = self.c, asym[lo - 1]
            for m in range(lo - 1, hi + 1):
                u, v = t[m], t[m + 1]
                acc += c[v][u] - c[u][v]
                asym[m + 1] = acc
        else:
            window = np.asarray(t[lo - 1 : hi + 2])
            steps = np.cumsum(self.flip[window[:-1], window[1:]]) + asym[lo - 1]
            asym[lo : hi + 2] = steps.tolist()
        shift = asym[hi + 1] - old
        if not shift:
            return
        if hi + 2 <= len(asym) - hi - 2:
            asym[: hi + 2] = [x - shift for x in asym[: hi + 2]]
        else:
            asym[hi + 2 :] = [x + shift for x in asym[hi + 2 :]]

    def two_opt_delta(self, i: int, j: int) -> float:
        """Change of F when positions i+1..j are reversed (0 <= i, i+2 <= j <= len-2)."""
        t, c = self.t, self.c
        a, b, x, y = t[i], t[i + 1], t[j], t[j + 1]
        inner = self.asym[j] - self.asym[i + 1]
        return c[a][x] + c[b][y] - c[a][b] - c[x][y] + inner

    def two_opt(self, i: int, j: int) -> list[int]:
        self.cost += self.two_opt_delta(i, j)
        t = self.t
        t[i + 1 : j + 1] = t[j:i:-1]
        self.reindex(i + 1, j)
        return [t[i], t[i + 1], t[j], t[j + 1]]

    def or_opt_delta(self, s: int, e: int, g: int) -> float:
        """Change of F when positions s..e move, unreversed, between positions g and g+1."""
        t, c = self.t, self.c
        ps, fs, fe, ne, fg, ng = t[s - 1], t[s], t[e], t[e + 1], t[g], t[g + 1]
        return c[ps][ne] - c[ps][fs] - c[fe][ne] + c[fg][fs] + c[fe][ng] - c[fg][ng]

    def or_opt(self, s: int, e: int, g: int) -> list[int]:
        self.cost += self.or_opt_delta(s, e, g)
        t = self.t
        touched = [t[s - 1], t[s], t[e], t[e + 1], t[g], t[g + 1]]
        seg = t[s : e + 1]
        if g > e:
            t[s : g + 1] = t[e + 1 : g + 1] + seg
            self.reindex(s, g)
        else:
            t[g + 1 : e + 1] = seg + t[g + 1 : s]
            self.reindex(g + 1, e)
        return touched

    def swap_delta(self, i: int, j: int, k: int, flip_b: bool = False,
                   flip_c: bool = False) -> float:
        """Change of F when B = positions i+1..j and C = j+1..k trade places, either of them
        flown backwards if flipped (0 <= i < j < k <= len-2)."""
        t, c, asym = self.t, self.c, self.asym
        x1, y1, x2, y2, x3, y3 = t[i], t[i + 1], t[j], t[j + 1], t[k], t[k + 1]
        c_in, c_out = (x3, y2) if flip_c else (y2, x3)
        b_in, b_out = (x2, y1) if flip_b else (y1, x2)
        delta = c[x1][c_in] + c[c_out][b_in] + c[b_out][y3] - c[x1][y1] - c[x2][y2] - c[x3][y3]
        if flip_b:
            delta += asym[j] - asym[i + 1]
        if flip_c:
            delta += asym[k] - asym[j + 1]
        return delta

    def swap(self, i: int, j: int, k: int, flip_b: bool = False,
             flip_c: bool = False) -> list[int]:
        self.cost += self.swap_delta(i, j, k, flip_b, flip_c)
        t = self.t
        touched = [t[i], t[i + 1], t[j], t[j + 1], t[k], t[k + 1]]
        seg_b, seg_c = t[i + 1 : j + 1], t[j + 1 : k + 1]
        t[i + 1 : k + 1] = (seg_c[::-1] if flip_c else seg_c) + (seg_b[::-1] if flip_b else seg_b)
        self.reindex(i + 1, k)
        return touched

    def or3_opt(self, a: int, b: int, nbrs: list[list[int]]) -> list[int] | None:
        """The first improving Or-3opt move with new edges a -> b and e -> succ(a).

        The three removed edges leave a, pred(b) and some e; the move is valid when they come
        in that cyclic order along the tour, and the third new edge pred(b) -> succ(e) closes
        it. e is drawn from the neighbours of succ(a), and only while the gain so far stays
        positive (the Lin-Kernighan rule). At the same three cuts the segments may also trade
        places flown backwards (the 3-opt moves that reverse), which costs little to check.
        """
        pos, t, c = self.pos, self.t, self.c
        p, q = pos[a], pos[b] - 1
        s, pb = t[p + 1], t[q]
        if q == p:
            return None
        gain = c[a][s] - c[a][b] + c[pb][b]
        for e in nbrs[s][:OR3_NEIGHBOURS]:
            if c[e][s] >= gain:
                continue
            r = pos[e]
            if not (p < q < r or q < r < p or r < p < q):
                continue
            i, j, k = sorted((p, q, r))
            for flips in FLIPS:
                if self.swap_delta(i, j, k, *flips) < -EPS:
                    return self.swap(i, j, k, *flips)
        return None

    def improve(self, a: int, nbrs: list[list[int]]) -> list[int] | None:
        """Apply the first improving move around target `a`; return the targets it touched.

        Every move tried adds an edge between `a` and a neighbour b, and b is skipped unless
        that edge is cheaper than an edge at `a` now (the usual neighbour-list rule). Or-opt
        moves a segment of 1-3 targets that starts at `a` to just after b, or one that ends
        at `a` to just before b; Or-3opt, the most expensive, comes last.
        """
        pos, last, t, c = self.pos, len(self.t) - 2, self.t, self.c
        two_opt_delta, or_opt_delta = self.two_opt_delta, self.or_opt_delta
        p = pos[a]
        into_a, out_of_a = c[t[p - 1]][a], c[a][t[p + 1]]
        limit = into_a if into_a > out_of_a else out_of_a
        for b in nbrs[a]:
            ab, ba = c[a][b], c[b][a]
            if ab >= limit and ba >= limit:
                continue
            q = pos[b]
            # 2-opt: (p, q) and (p - 1, q - 1) add a -> b; (q, p) and (q - 1, p - 1) add b -> a.
            for i, j in ((p, q), (p - 1, q - 1)) if ab < limit else ():
                if i >= 0 and i + 2 <= j <= last and two_opt_delta(i, j) < -EPS:
                    return self.two_opt(i, j)
            for i, j in ((q, p), (q - 1, p - 1)) if ba < limit else ():
                if i >= 0 and i + 2 <= j <= last and two_opt_delta(i, j) < -EPS:
                    return self.two_opt(i, j)
            for length in (1, 2, 3):
                if ba < into_a:
                    s, e, g = p, p + length - 1, q
                    if e <= last and (g > e or g < s - 1) and or_opt_delta(s, e, g) < -EPS:
                        return self.or_opt(s, e, g)
                if ab < out_of_a:
                    s, e, g = p - length + 1, p, q - 1
                    if s >= 1 and (g > e or g < s - 1) and or_opt_delta(s, e, g) < -EPS:
                        return self.or_opt(s, e, g)
            if ab < out_of_a and (touched := self.or3_opt(a, b, nbrs)) is not None:
                return touched
        return None

    def local_search(self, nbrs: list[list[int]], active: deque[int]) -> None:
        queued = [False] * len(self.t)
        for a in active:
            queued[a] = True
        while active:
            a = active.popleft()
            queued[a] = False
            touched = self.improve(a, nbrs)
            if touched is None:
                continue
            for x in (a, *touched):
                if x != 0 and not queued[x]:
                    queued[x] = True
                    active.append(x)

    def double_bridge(self, rng: random.Random) -> list[int]:
        """Kick: consecutive segments B C D become D C B (a 4-change); each is flown backwards
        with probability KICK_FLIP."""
        t, w, c, asym = self.t, len(self.t) - 2, self.c, self.asym
        if w > 4 * KICK_SPAN:
            lengths = [rng.randint(1, KICK_SPAN) for _ in range(3)]
            p1 = rng.randint(1, w + 1 - sum(lengths))
            p2, p3 = p1 + lengths[0], p1 + lengths[0] + lengths[1]
            p4 = p3 + lengths[2]
        else:
            p1, p2, p3, p4 = sorted(rng.sample(range(1, w + 2), 4))
        touched = [t[p - d] for p in (p1, p2, p3, p4) for d in (1, 0)]
        moved: list[int] = []
        last, delta = t[p1 - 1], 0.0
        for lo, hi in ((p3, p4), (p2, p3), (p1, p2)):
            seg = t[lo:hi]
            if rng.random() < KICK_FLIP:
                seg.reverse()
                delta += asym[hi - 1] - asym[lo]
            delta += c[last][seg[0]]
            last = seg[-1]
            moved += seg
        delta += c[last][t[p4]]
        self.cost += delta - sum(c[touched[m]][touched[m + 1]] for m in range(0, 8, 2))
        t[p1:p4] = moved
        self.reindex(p1, p4 - 1)
        return touched

    def mark(self) -> tuple[float, list[int]]:
        """Start a trial: returns what `undo` needs to come back here."""
        self.lo, self.hi = len(self.t), 0
        return self.cost, self.t[:]

    def undo(self, saved: tuple[float, list[int]]) -> None:
        lo, hi = self.lo, self.hi
        self.cost = saved[0]
        self.t[lo : hi + 1] = saved[1][lo : hi + 1]
        self.reindex(lo, hi)


def neighbour_lists(distances: np.ndarray, count: int) -> list[list[int]]:
    """For each node, the `count` nearest targets (origin excluded), nearest first."""
    n = distances.shape[0]
    count = min(count, n - 2)
    d = distances[:, 1:].copy()
    d[np.arange(1, n), np.arange(0, n - 1)] = np.inf
    part = np.argpartition(d, count - 1, axis=1)[:, :count]
    rows = np.arange(n)[:, None]
    near = part[rows, np.argsort(d[rows, part], axis=1, kind="stable")] + 1
    return near.tolist()


def refine(
    costs: np.ndarray,
    distances: np.ndarray,
    order: np.ndarray,
    kicks: int = 0,
    rng: np.random.Generator | None = None,
    neighbours: int = 10,
    deadline: float | None = None,
) -> np.ndarray:
    """Improve `order` on F by local search, then up to `kicks` rounds of iterated local search.

    A kick is kept only if local search from it ends with a lower F, so F never rises. With a
    `deadline` (a `time.perf_counter()` value) the kicks also stop when it has passed; the
    first descent always completes. The kicks follow `rng` (fixed seed, fixed kicks), so a
    longer run replays a shorter one first and is never worse.
    """
    w = len(order)
    if w < 3:
        return np.asarray(order, dtype=np.int64).copy()
    tour = _Tour(costs, [0, *(int(x) for x in order), 0])
    nbrs = neighbour_lists(distances, neighbours)
    tour.local_search(nbrs, deque(tour.t[1:-1]))
    if kicks and w >= 8:
        kick_rng = random.Random(int((rng or np.random.default_rng(0)).integers(2**63)))
        for _ in range(kicks):
            if deadline is not None and time.perf_counter() >= deadline:
                break
            saved = tour.mark()
            touched = tour.double_bridge(kick_rng)
            tour.local_search(nbrs, deque(x for x in touched if x != 0))
            if tour.cost > saved[0] - EPS:
                tour.undo(saved)
    return np.asarray(tour.t[1:-1], dtype=np.int64)
