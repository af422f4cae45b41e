"""Linear programs whose answers are proofs: HiGHS finds them, exact bounds confirm them.

Every LP here is ``max cᵀz  s.t.  G z ≤ h,  lo ≤ z ≤ hi`` with float64 data taken as the exact
rationals they store and a finite box. HiGHS (``highspy``) solves in
floating point with tolerances, so its optimum may be slightly wrong; it is used only as a
hint. The answer that counts is a rigorous upper bound from its dual multipliers, the
safe-bound argument of Neumaier & Shcherbina (Math. Programming 99, 2004): for any y ≥ 0
and any feasible z,

    cᵀz = yᵀGz + (c − Gᵀy)ᵀz ≤ yᵀh + max over the box of rᵀz,   r = c − Gᵀy,

whatever y is — a wrong or inaccurate y only loosens the bound. ``upper_bound`` evaluates the
right-hand side in float64 with every rounding error bounded a priori: a sum of k products
computed in any order (numpy's pairwise or BLAS blocked sums included, with or without fused
multiply-add) is within γ_k·Σ|aᵢbᵢ| of the exact sum, γ_k = k·u/(1 − k·u), u = 2⁻⁵³, plus
2⁻¹⁰⁷⁴ per operation for underflow. r is enclosed in [r − e, r + e], the box term is taken at
the worst corner of that interval times the box, and the final sum is inflated by its own
error bound (all bounds with a factor 4 of headroom) and rounded up one more double. A bound
that overflows is +inf: no claim. The solver's primal point is a candidate only: callers
replay it (on the reference evaluator, or in exact arithmetic) before they report it.

Many small LPs are solved as one block-diagonal LP (their objectives summed: the blocks are
independent, so each block's part of an optimum is optimal for that block), which costs one
HiGHS call instead of one per LP. If that call does not end optimal (one block infeasible
or unbounded), the blocks are solved one by one; a block without multipliers gets y = 0,
whose bound is the box bound: still sound.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import highspy
import numpy as np

U = 2.0**-53  # unit roundoff of float64
ETA = 2.0**-1074  # smallest subnormal: the absolute error of an underflowing operation
BIG = 1e15  # boxes wider than this are refused for slack LPs (no useful bound)


def gamma(k: int) -> float:
    """γ_k = k·u / (1 − k·u), the relative error bound of a k-term sum of products."""
    return k * U / (1.0 - k * U)


@dataclass(frozen=True)
class LP:
    """max cᵀz subject to G z ≤ h and lo ≤ z ≤ hi (finite), all float64."""

    c: np.ndarray  # (n,)
    G: np.ndarray  # (m, n)
    h: np.ndarray  # (m,)
    lo: np.ndarray  # (n,)
    hi: np.ndarray  # (n,)


@dataclass(frozen=True)
class Solution:
    """``bound``: no feasible z has cᵀz > bound (rigorous, +inf when nothing is known).
    ``value``/``x``: the solver's optimum and point (a hint; NaN/None when it failed)."""

    bound: float
    value: float
    x: np.ndarray | None
    y: np.ndarray  # the multipliers the bound was computed from


def upper_bound(lp: LP, y: np.ndarray) -> float:
    """A rigorous upper bound on the LP's optimum from multipliers y (clipped to y ≥ 0)."""
    return float(upper_bounds([lp], [y])[0])


def upper_bounds(lps: Sequence[LP], ys: Sequence[np.ndarray]) -> np.ndarray:
    """``upper_bound`` of many LPs, vectorized over the LPs of each shape."""
    out = np.empty(len(lps))
    groups: dict[tuple[int, int], list[int]] = {}
    for i, lp in enumerate(lps):
        groups.setdefault(lp.G.shape, []).append(i)
    for (m, n), idx in groups.items():
        c = np.array([lps[i].c for i in idx]).reshape(len(idx), n)
        G = np.array([lps[i].G for i in idx]).reshape(len(idx), m, n)
        h = np.array([lps[i].h for i in idx]).reshape(len(idx), m)
        lo = np.array([lps[i].lo for i in idx]).reshape(len(idx), n)
        hi = np.array([lps[i].hi for i in idx]).reshape(len(idx), n)
        y = np.array([ys[i] for i in idx], dtype=np.float64).reshape(len(idx), m)
        y = np.where(np.isfinite(y) & (y > 0), y, 0.0)
        with np.errstate(all="ignore"):
            r = c - np.einsum("bmn,bm->bn", G, y)
            e_r = (
                4 * gamma(m + 2) * (np.abs(c) + np.einsum("bmn,bm->bn", np.abs(G), y))
                + 4 * (m + 2) * ETA
            )
            rl, rh = r - e_r, r + e_r
            corners = np.maximum(np.maximum(rl * lo, rl * hi), np.maximum(rh * lo, rh * hi))
            dual = y * h
            total = dual.sum(axis=1) + corners.sum(axis=1)
            err = (
                4 * gamma(m + n + 2) * (np.abs(dual).sum(axis=1) + np.abs(corners).sum(axis=1))
                + 4 * (m + n + 2) * ETA
            )
            bound = np.nextafter(total + err, np.inf)
        out[idx] = np.where(np.isfinite(bound), bound, np.inf)
    return out


def maximize(lps: Sequence[LP]) -> list[Solution]:
    """Solve every LP (one HiGHS call for all when it can) with a rigorous bound each."""
    if not lps:
        return []
    sols = _solve_blocks(lps)
    if sols is None:  # one at a time; a block without multipliers gets y = 0
        sols = [(_solve_blocks([lp]) or [(math.nan, None, np.zeros(len(lp.h)))])[0] for lp in lps]
    bounds = upper_bounds(lps, [y for _, _, y in sols])
    return [Solution(float(b), value, x, y) for b, (value, x, y) in zip(bounds, sols, strict=True)]


Hint = tuple[float, np.ndarray | None, np.ndarray]  # the solver's value, point, multipliers


def _solve_blocks(lps: Sequence[LP]) -> list[Hint] | None:
    """HiGHS on the block-diagonal LP; None unless it ends optimal."""
    c = np.concatenate([lp.c for lp in lps])
    if not np.isfinite(c).all() or not all(np.isfinite(lp.h).all() for lp in lps):
        return None
    # the block-diagonal matrix in compressed columns, block by block (column-major nonzeros)
    index, value, counts = [], [], []
    row = col = 0
    for lp in lps:
        Gt = lp.G.T
        k, r = np.nonzero(Gt)
        index.append(r + row)
        value.append(Gt[k, r])
        counts.append(np.bincount(k, minlength=Gt.shape[0]))
        row, col = row + lp.G.shape[0], col + lp.G.shape[1]
    start = np.concatenate([[0], np.cumsum(np.concatenate(counts))]).astype(np.int32)
    model = highspy.HighsLp()
    model.num_col_, model.num_row_ = col, row
    model.col_cost_ = -c  # minimize -cᵀz
    model.col_lower_ = np.concatenate([lp.lo for lp in lps])
    model.col_upper_ = np.concatenate([lp.hi for lp in lps])
    model.row_lower_ = np.full(row, -highspy.kHighsInf)
    model.row_upper_ = np.concatenate([lp.h for lp in lps])
    model.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    model.a_matrix_.start_ = start
    model.a_matrix_.index_ = np.concatenate(index).astype(np.int32)
    model.a_matrix_.value_ = np.concatenate(value)
    solver = highspy.Highs()
    solver.setOptionValue("output_flag", False)
    if solver.passModel(model) == highspy.HighsStatus.kError:  # (kWarning: tiny values dropped)
        return None
    solver.run()
    if solver.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        return None
    solution = solver.getSolution()
    x_all = np.asarray(solution.col_value, dtype=np.float64)
    # minimization: a binding <= row has dual <= 0; the multipliers of max cᵀz are -dual
    y_all = -np.asarray(solution.row_dual, dtype=np.float64) if row else np.zeros(0)
    out: list[Hint] = []
    col = row = 0
    for lp in lps:
        n, m = len(lp.c), len(lp.h)
        x = x_all[col : col + n]
        out.append((float(lp.c @ x), x, y_all[row : row + m]))
        col, row = col + n, row + m
    return out


Polytope = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # G, h, lo, hi


def maximize_directions(items: Sequence[tuple[Polytope, np.ndarray]]) -> list[np.ndarray]:
    """For each (polytope {G z ≤ h, lo ≤ z ≤ hi}, directions C): rigorous upper bounds of
    max cᵀz over the polytope for every row c of C — many directions over one polytope
    (supports, template hulls).

    With few variables, the polytope's vertices (Qhull, from an interior point; the interior
    points of all polytopes come from one HiGHS call) give each direction's optimal vertex;
    the multipliers of the constraints tight there (least squares, non-negative least
    squares at degenerate vertices) feed ``upper_bounds``, which makes the answer rigorous
    whatever their accuracy. A polytope Qhull cannot handle (flat, empty, too many
    variables), or whose multipliers non-negative least squares cannot find, goes to
    ``maximize``."""
    out: list[np.ndarray | None] = [None] * len(items)
    vertexable = [
        i
        for i, ((G, *_), C) in enumerate(items)
        if G.shape[1] <= VERTEX_DIM and len(C) >= _VERTEX_MIN
    ]
    found = vertices([items[i][0] for i in vertexable])
    for i, V in zip(vertexable, found, strict=True):
        (G, h, lo, hi), C = items[i]
        ys = None if V is None else _vertex_multipliers(G, h, lo, hi, C, V)
        if ys is not None:
            out[i] = upper_bounds([LP(c, G, h, lo, hi) for c in C], ys)
    rest = [i for i, got in enumerate(out) if got is None]
    lps = [LP(c, *items[i][0]) for i in rest for c in items[i][1]]
    sols = iter(maximize(lps))
    for i in rest:
        out[i] = np.array([next(sols).bound for _ in items[i][1]])
    return [o for o in out if o is not None]


VERTEX_DIM = 6  # vertex enumeration for polytopes of at most this many variables...
_VERTEX_MIN = 8  # ... asked for at least this many directions
TIGHT = 1e-7  # relative slack within which a constraint counts as tight at a vertex


def vertices(polytopes: Sequence[Polytope]) -> list[np.ndarray | None]:
    """The vertices of each polytope {G z ≤ h, lo ≤ z ≤ hi} (Qhull's halfspace
    intersection from a Chebyshev centre; the centres of all come from one HiGHS call), or
    None when it is (nearly) flat or empty or Qhull fails. Float results: a hint, which
    callers make rigorous (multipliers) or use only where a wrong answer is still sound."""
    from scipy.spatial import HalfspaceIntersection, QhullError

    out: list[np.ndarray | None] = []
    for (G, h, lo, hi), center in zip(polytopes, _chebyshev(polytopes), strict=True):
        if center is None:
            out.append(None)
            continue
        n = G.shape[1]
        A = np.vstack([G, np.eye(n), -np.eye(n)])
        b = np.concatenate([h, hi, -lo])
        try:
            V = HalfspaceIntersection(np.column_stack([A, -b]), center).intersections
        except (QhullError, ValueError):
            V = None
        out.append(V if V is not None and len(V) and np.isfinite(V).all() else None)
    return out


def _vertex_multipliers(
    G: np.ndarray, h: np.ndarray, lo: np.ndarray, hi: np.ndarray, C: np.ndarray, V: np.ndarray
) -> list[np.ndarray] | None:
    """Multipliers y ≥ 0 of G's rows for each direction of C, from the vertex (of V) where
    the direction is largest: at a simple vertex (exactly n tight rows) the square system
    A_Tᵀ y = c, all of them in one batched solve; at other vertices, or where that gives a
    negative multiplier, least squares and then non-negative least squares on the tight
    rows. Any y ≥ 0 makes ``upper_bounds`` rigorous; these make it tight."""
    from scipy.optimize import nnls

    n = G.shape[1]
    A = np.vstack([G, np.eye(n), -np.eye(n)])
    b = np.concatenate([h, hi, -lo])
    scale = 1.0 + np.abs(b)
    best = np.argmax(V @ C.T, axis=0)  # each direction's optimal vertex
    tight = (b[:, None] - A @ V.T) <= TIGHT * scale[:, None]  # (rows, vertices)
    count = tight.sum(axis=0)
    ys = np.zeros((len(C), len(b)))
    simple = np.flatnonzero(count[best] == n)
    if len(simple):
        rows = np.nonzero(tight.T[best[simple]])[1].reshape(-1, n)  # ascending per vertex
        At = np.transpose(A[rows], (0, 2, 1))  # (k, n, n): the tight rows as columns
        with np.errstate(all="ignore"):
            try:
                Y = np.linalg.solve(At, C[simple][:, :, None])[:, :, 0]
            except np.linalg.LinAlgError:  # a singular one: each alone below
                Y = np.full((len(simple), n), -1.0)
        ok = np.isfinite(Y).all(axis=1) & (Y >= 0).all(axis=1)
        ys[simple[ok][:, None], rows[ok]] = Y[ok]
        rest = np.setdiff1d(np.arange(len(C)), simple[ok])
    else:
        rest = np.arange(len(C))
    for vi in np.unique(best[rest]):  # the directions optimal at one vertex share its rows
        rows_v = np.flatnonzero(tight[:, vi])
        dirs = rest[best[rest] == vi]
        if not len(rows_v):
            continue
        At = A[rows_v].T
        Y, *_ = np.linalg.lstsq(At, C[dirs].T, rcond=None)
        for col in np.flatnonzero((Y < 0).any(axis=0)):  # degenerate vertex: stay in the cone
            try:
                Y[:, col], _ = nnls(At, C[dirs[col]])
            except RuntimeError:  # nnls gave up (its iteration limit): LPs decide instead
                return None
        ys[np.ix_(dirs, rows_v)] = np.maximum(Y.T, 0.0)
    m = G.shape[0]
    return list(ys[:, :m])  # the box's multipliers are implicit in upper_bound's box term


def _chebyshev(polytopes: Sequence[Polytope]) -> list[np.ndarray | None]:
    """For each polytope a point strictly inside (the centre of the largest ball), or None
    when it is (nearly) flat or empty; one HiGHS call for all."""
    lps = []
    for G, h, lo, hi in polytopes:
        n = G.shape[1]
        A = np.vstack([G, np.eye(n), -np.eye(n)])
        b = np.concatenate([h, hi, -lo])
        width = float(np.abs(b).max(initial=1.0))
        c = np.zeros(n + 1)
        c[n] = 1.0
        lps.append(
            LP(
                c,
                np.column_stack([A, np.linalg.norm(A, axis=1)]),
                b,
                np.append(np.full(n, -BIG), 0.0),
                np.append(np.full(n, BIG), width),
            )
        )
    out: list[np.ndarray | None] = []
    for lp, sol in zip(lps, maximize(lps), strict=True):
        width = float(lp.hi[-1])
        ok = sol.x is not None and sol.value > 1e-9 * (1.0 + width)
        out.append(sol.x[:-1] if ok and sol.x is not None else None)
    return out


@dataclass(frozen=True)
class SlackLP:
    """The largest common slack s of the rows of {z : G z ≤ h} in a box, each row scaled by
    a power of two to largest coefficient in [1, 2) (exactly, so the polytope is the same):
    s > 0 means a point satisfies every row strictly, and a rigorous bound s ≤ b < 0
    proves the polytope empty."""

    lp: LP
    n: int  # the original variables are z[:n]; z[n] is s


def slack_lp(G: np.ndarray, h: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> SlackLP | None:
    """The slack LP of a polytope in a box, or None when the box is too wide for a useful
    bound (|bounds| > BIG) or a row is zero everywhere (the caller decides those exactly)."""
    if (
        not (np.isfinite(lo).all() and np.isfinite(hi).all())
        or max(np.abs(lo).max(initial=0.0), np.abs(hi).max(initial=0.0)) > BIG
    ):
        return None
    top = np.abs(G).max(axis=1) if G.shape[0] else np.zeros(0)
    if (top == 0).any() or not np.isfinite(top).all():
        return None
    _, e = np.frexp(top)
    Gs, hs = np.ldexp(G, -(e[:, None] - 1)), np.ldexp(h, -(e - 1))
    exact = (np.ldexp(Gs, e[:, None] - 1) == G).all(axis=1) & (np.ldexp(hs, e - 1) == h)
    Gs, hs = np.where(exact[:, None], Gs, G), np.where(exact, hs, h)
    scale = np.where(exact, 1.0, top)
    with np.errstate(all="ignore"):
        worst = np.maximum(Gs * lo, Gs * hi).sum(axis=1) - hs  # >= each row's excess
    s_lo = -float(np.max(worst / scale, initial=0.0)) * 2 - 1.0
    if not math.isfinite(s_lo):
        return None
    n = G.shape[1]
    c = np.zeros(n + 1)
    c[n] = 1.0
    return SlackLP(
        LP(c, np.column_stack([Gs, scale]), hs, np.append(lo, s_lo), np.append(hi, 1.0)), n
    )
