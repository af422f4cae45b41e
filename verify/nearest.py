"""The leaf boxes near each point, for the L∞ robustness search, without a pass over every
leaf for every point.

The search needs, per point, the leaves at the smallest distance, and every leaf within a
cap of it. ``Dense`` computes the whole (points × leaves) matrix, which is the cheapest for a
few points. ``Indexed`` uses the tree itself as a bounding-volume hierarchy: each node gets
the bounding box of the leaves of interest beneath it, and the distance to a node's box is
at most the distance to any leaf box beneath it. That holds for the floats too: the distance
is the same float operations on smaller lower ends and larger upper ends, and rounding is
monotonic. So a subtree whose bound exceeds a point's cap holds no leaf within it, and a leaf
node's bound is that leaf's distance, the same value as ``Dense`` computes (it takes a
maximum, which is exact, in another order; only the sign of a zero could differ, which no
comparison sees). It is used when every input may move.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from icct.ir import Policy
from icct.ir.floats import DBL_MAX

from .perturbation import Query
from .regions import Regions, node_arrays, per_region


def distances(
    lo: np.ndarray, hi: np.ndarray, x: np.ndarray, q: Query, shape: tuple[int, ...]
) -> np.ndarray:
    """Weighted L∞ distances over the movable inputs from points to boxes, inf where a fixed
    input lies outside the box. ``lo[k]``, ``hi[k]`` and ``x[k]`` are input k's columns,
    broadcasting to ``shape``."""
    d = np.zeros(shape)
    below, above = np.empty(shape), np.empty(shape)  # reused for every input
    with np.errstate(over="ignore"):  # a gap beyond DBL_MAX is inf: rounded up
        for k in np.flatnonzero(q.movable):
            gap = np.maximum(
                np.subtract(lo[k], x[k], out=below),
                np.subtract(x[k], hi[k], out=above),
                out=below,
            )
            if q.width[k] != 1.0:
                gap /= q.width[k]
            np.maximum(d, gap, out=d)
    fixed = np.flatnonzero(~q.movable)
    if not len(fixed):
        return d
    ok = np.ones(shape, dtype=bool)
    for k in fixed:
        ok &= (lo[k] <= x[k]) & (x[k] <= hi[k])
    return np.where(ok, d, np.inf)


class Dense:
    """The (P, R) distances from every point to every row's leaf box."""

    def __init__(self, reg: Regions, q: Query, X: np.ndarray, rows: np.ndarray) -> None:
        lo, hi = reg.lo[rows].T, reg.hi[rows].T  # (n, R): one contiguous row per input
        self.d = distances(lo, hi, X.T[:, :, None], q, (len(X), len(rows)))

    def nearest(self) -> tuple[np.ndarray, np.ndarray]:
        """Per point: the first row at the smallest distance, and whether it is finite."""
        near = np.argmin(self.d, axis=1)
        return near, np.isfinite(self.d[np.arange(len(self.d)), near])

    def within(self, cap: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The (point, row) pairs at a finite distance of at most the point's cap, in
        point then row order."""
        p, k = np.nonzero(np.isfinite(self.d) & (self.d <= cap[:, None]))
        return p, k


FEW = 20_000  # up to this many points × rows, a search compares every row
SLACK = 1e-6  # the nearest search keeps the pairs within this (relative) of the nearest


class _Hierarchy(NamedTuple):
    lo: np.ndarray  # (N, n) per tree node: the smallest lower end of the rows beneath
    hi: np.ndarray  # (N, n) the largest upper end (an empty subtree: lo inf, hi -inf)
    row: np.ndarray  # (N,) intp: a leaf node's row, -1 for splits and other leaves
    split: np.ndarray  # (N,) bool
    children: np.ndarray  # (N, 2) intp: the true and the false child


def _build(policy: Policy, reg: Regions, rows: np.ndarray) -> _Hierarchy:
    a = node_arrays(policy)
    n_nodes, n = len(policy.nodes), reg.lo.shape[1]
    lo, hi = np.full((n_nodes, n), np.inf), np.full((n_nodes, n), -np.inf)
    row = np.full(n_nodes, -1, dtype=np.intp)
    ids = reg.leaf[rows]
    lo[ids], hi[ids], row[ids] = reg.lo[rows], reg.hi[rows], np.arange(len(rows))
    split = a.feature >= 0
    levels = [np.zeros(1, dtype=np.intp)]
    while True:
        s = levels[-1][split[levels[-1]]]
        if not len(s):
            break
        levels.append(np.concatenate([a.true[s], a.false[s]]))
    for level in reversed(levels):
        s = level[split[level]]
        lo[s] = np.minimum(lo[a.true[s]], lo[a.false[s]])
        hi[s] = np.maximum(hi[a.true[s]], hi[a.false[s]])
    return _Hierarchy(lo, hi, row, split, np.stack([a.true, a.false], axis=1))


class Indexed:
    """The same answers as ``Dense``, by a descent of the tree's bounding boxes."""

    def __init__(
        self, h: _Hierarchy, reg: Regions, q: Query, X: np.ndarray, rows: np.ndarray
    ) -> None:
        assert q.movable.all()  # with fixed inputs the search keeps to the dense matrix
        self.h, self.reg, self.q, self.X, self.rows = h, reg, q, X, rows
        self.weighted = bool((q.width != 1.0).any())
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    def _at(self, p: np.ndarray, node: np.ndarray) -> np.ndarray:
        """The distance from each point to each node's box, every input moving: the same
        value as ``distances`` (max is exact), in one array pass."""
        x = self.X[p]
        gap = np.maximum(self.h.lo[node] - x, x - self.h.hi[node])
        if self.weighted:
            gap /= self.q.width
        return gap.max(axis=1, initial=0.0)

    def nearest(self) -> tuple[np.ndarray, np.ndarray]:
        h, P = self.h, len(self.X)
        node = np.zeros(P, dtype=np.intp)
        while True:  # greedy: into the child whose box is nearer, down to a leaf
            at = np.flatnonzero(h.split[node])
            if not len(at):
                break
            t, f = h.children[node[at]].T
            d = self._at(np.concatenate([at, at]), np.concatenate([t, f]))
            node[at] = np.where(d[: len(at)] <= d[len(at) :], t, f)
        # a leaf's distance: the smallest is at most this, and each leaf found lowers it
        with np.errstate(over="ignore"):
            cap = self._at(np.arange(P), node) * (1 + SLACK) + 1e-290
        p, k, d = self._search(cap, shrink=True)
        near = d <= cap[p]  # cap is now a little above the smallest: keep what is within
        self._last = (cap, p[near], k[near], d[near])
        best = np.full(P, np.inf)
        np.minimum.at(best, p, d)
        first = np.full(P, np.iinfo(np.intp).max)
        at_min = d == best[p]
        np.minimum.at(first, p[at_min], k[at_min])  # the first row at the smallest
        has = np.isfinite(best)
        return np.where(has, first, 0), has

    def within(self, cap: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """As ``Dense.within``. The pairs found are kept with their caps: a point whose cap
        is at most its kept one is answered from them, without a search."""
        if self._last is None:
            self._last = (cap.copy(), *self._search(cap.copy(), False))
        else:
            old_cap, p0, k0, d0 = self._last
            again = np.flatnonzero(~(cap <= old_cap))
            if len(again):
                p1, k1, d1 = (
                    self._few(cap, again)
                    if len(again) * len(self.rows) <= FEW
                    else self._search(cap.copy(), False, again)
                )
                stay = ~np.isin(p0, again)
                kept = old_cap.copy()
                kept[again] = cap[again]
                p = np.concatenate([p0[stay], p1])
                k = np.concatenate([k0[stay], k1])
                d = np.concatenate([d0[stay], d1])
                order = np.lexsort((k, p))
                self._last = (kept, p[order], k[order], d[order])
        _, p, k, d = self._last
        inside = d <= cap[p]
        return p[inside], k[inside]

    def _few(
        self, cap: np.ndarray, points: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``_search`` for a few points: their distances to every row (one array pass costs
        less than a descent level by level)."""
        d = Dense(self.reg, self.q, self.X[points], self.rows).d
        i, k = np.nonzero(np.isfinite(d) & (d <= cap[points][:, None]))
        return points[i], k, d[i, k]

    def _search(
        self, cap: np.ndarray, shrink: bool, points: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every (point, row, distance) within the cap, level by level down the tree, for
        ``points`` (all by default); ``shrink``: each point's cap (changed in place) drops to
        just above the nearest leaf found so far. All pairs within the final cap are then
        found (their nodes were never above a cap); farther ones found before may be among
        them."""
        h = self.h
        none = np.zeros(0, dtype=np.intp)
        ps, ks, ds = [none], [none], [np.zeros(0)]
        p = np.arange(len(self.X)) if points is None else points
        node = np.zeros(len(p), dtype=np.intp)
        np.minimum(cap, DBL_MAX, out=cap)  # then d <= cap holds for finite d only
        while len(p):
            d = self._at(p, node)
            keep = d <= cap[p]
            p, node, d = p[keep], node[keep], d[keep]
            r = h.row[node]
            found = r >= 0
            if found.any():
                ps.append(p[found])
                ks.append(r[found])
                ds.append(d[found])
                if shrink:  # with a margin, so that the caller's next caps often fit in it
                    with np.errstate(over="ignore"):
                        np.minimum.at(cap, ps[-1], ds[-1] * (1 + SLACK) + 1e-290)
            inner = h.split[node]
            p, node = np.repeat(p[inner], 2), h.children[node[inner]].ravel()
        p, k, d = np.concatenate(ps), np.concatenate(ks), np.concatenate(ds)
        order = np.lexsort((k, p))
        return p[order], k[order], d[order]


Near = Dense | Indexed


def hierarchy(
    policy: Policy, reg: Regions, key: tuple[object, ...], rows: np.ndarray
) -> _Hierarchy:
    """The bounding boxes for ``rows`` of ``reg``, which ``key`` determines; kept for the
    last 4 regions and keys (two (nodes × inputs) arrays each, 32 MB for 100k leaves and
    10 inputs)."""
    return per_region(
        policy, "verify.leaf_hierarchy", reg, key, lambda: _build(policy, reg, rows), 4
    )
