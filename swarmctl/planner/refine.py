"""Refinement on F: 2-opt and Or-opt local search, then optional double-bridge kicks.

F is an asymmetric TSP (see `fitness`), so a 2-opt move changes more than its two new edges:
the reversed segment is flown the other way round, and each of its legs now carries the
processing time of its other end. Prefix sums of the forward and backward leg costs along the
tour make that change O(1) per move. Candidate moves come from each target's nearest
neighbours, and only targets next to a change are looked at again ("don't look" bits), so a
pass over a tour of W targets costs O(W * neighbours) rather than O(W^2).
"""

from __future__ import annotations

from collections import deque

import numpy as np

EPS = 1e-9
"""Smallest F decrease taken as an improvement (guards against float round-off cycles)."""


class _Tour:
    """A closed tour [origin, ..., origin] with positions and prefix sums of leg costs."""

    def __init__(self, costs: np.ndarray, nodes: list[int]):
        self.matrix = costs
        self.c = costs.tolist()
        self.t = nodes
        self.pos = [0] * len(nodes)
        self.sf = np.zeros(len(nodes))
        self.sb = np.zeros(len(nodes))
        self.reindex(1, len(nodes) - 2)

    @property
    def cost(self) -> float:
        return float(self.sf[-1])

    def reindex(self, lo: int, hi: int) -> None:
        """Refresh positions lo..hi and the prefix sums after positions lo..hi changed.

        Legs outside the window are unchanged, so later prefix sums only shift by a constant.
        """
        t, pos = self.t, self.pos
        for p in range(lo, hi + 1):
            pos[t[p]] = p
        window = np.asarray(t[lo - 1 : hi + 2])
        for sums, legs in ((self.sf, self.matrix[window[:-1], window[1:]]),
                           (self.sb, self.matrix[window[1:], window[:-1]])):
            fresh = sums[lo - 1] + np.cumsum(legs)
            shift = fresh[-1] - sums[hi + 1]
            sums[lo : hi + 2] = fresh
            sums[hi + 2 :] += shift

    def two_opt_delta(self, i: int, j: int) -> float:
        """Change of F when positions i+1..j are reversed (0 <= i, i+2 <= j <= len-2)."""
        t, c = self.t, self.c
        a, b, x, y = t[i], t[i + 1], t[j], t[j + 1]
        inner = (self.sb[j] - self.sb[i + 1]) - (self.sf[j] - self.sf[i + 1])
        return c[a][x] + c[b][y] - c[a][b] - c[x][y] + inner

    def two_opt(self, i: int, j: int) -> list[int]:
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

    def improve(self, a: int, neighbours: list[int]) -> list[int] | None:
        """Apply the first improving move around target `a`; return the targets it touched.

        Every move tried adds an edge between `a` and a neighbour b, and b is skipped unless
        that edge is cheaper than an edge at `a` now (the usual neighbour-list rule). Or-opt
        moves a segment of 1-3 targets that starts at `a` to just after b, or one that ends
        at `a` to just before b.
        """
        pos, last, t, c = self.pos, len(self.t) - 2, self.t, self.c
        p = pos[a]
        into_a, out_of_a = c[t[p - 1]][a], c[a][t[p + 1]]
        limit = max(into_a, out_of_a)
        for b in neighbours:
            ab, ba = c[a][b], c[b][a]
            if ab >= limit and ba >= limit:
                continue
            q = pos[b]
            for i, j in ((p, q), (q, p), (p - 1, q - 1), (q - 1, p - 1)):
                if i >= 0 and i + 2 <= j <= last and self.two_opt_delta(i, j) < -EPS:
                    return self.two_opt(i, j)
            for length in (1, 2, 3):
                if ba < into_a:
                    s, e, g = p, p + length - 1, q
                    if e <= last and (g > e or g < s - 1) and self.or_opt_delta(s, e, g) < -EPS:
                        return self.or_opt(s, e, g)
                if ab < out_of_a:
                    s, e, g = p - length + 1, p, q - 1
                    if s >= 1 and (g > e or g < s - 1) and self.or_opt_delta(s, e, g) < -EPS:
                        return self.or_opt(s, e, g)
        return None

    def local_search(self, nbrs: list[list[int]], active: deque[int]) -> None:
        queued = [False] * len(self.t)
        for a in active:
            queued[a] = True
        while active:
            a = active.popleft()
            queued[a] = False
            touched = self.improve(a, nbrs[a])
            if touched is None:
                continue
            for x in (a, *touched):
                if x != 0 and not queued[x]:
                    queued[x] = True
                    active.append(x)

    def double_bridge(self, rng: np.random.Generator) -> list[int]:
        """Swap two consecutive segments B and C: A B C D -> A C B D, the classic kick."""
        t = self.t
        cuts = np.sort(rng.choice(np.arange(1, len(t) - 1), size=3, replace=False))
        p1, p2, p3 = (int(x) for x in cuts)
        touched = [t[p1 - 1], t[p1], t[p2 - 1], t[p2], t[p3 - 1], t[p3]]
        t[p1:p3] = t[p2:p3] + t[p1:p2]
        self.reindex(p1, p3 - 1)
        return touched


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
) -> np.ndarray:
    """Improve `order` on F with 2-opt and Or-opt, then `kicks` rounds of iterated local search.

    A kick is kept only if local search from it ends with a lower F, so F never rises.
    """
    w = len(order)
    if w < 3:
        return np.asarray(order, dtype=np.int64).copy()
    tour = _Tour(costs, [0, *(int(x) for x in order), 0])
    nbrs = neighbour_lists(distances, neighbours)
    tour.local_search(nbrs, deque(tour.t[1:-1]))
    if kicks and w >= 8:
        rng = rng if rng is not None else np.random.default_rng(0)
        for _ in range(kicks):
            saved, best = tour.t[:], tour.cost
            touched = tour.double_bridge(rng)
            tour.local_search(nbrs, deque(x for x in touched if x != 0))
            if tour.cost > best - EPS:
                tour.t[:] = saved
                tour.reindex(1, w)
    return np.asarray(tour.t[1:-1], dtype=np.int64)
