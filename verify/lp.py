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
import scipy.sparse as sp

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
            e_r = 4 * gamma(m + 2) * (np.abs(c) + np.einsum("bmn,bm->bn", np.abs(G), y)) \
                + 4 * (m + 2) * ETA
            rl, rh = r - e_r, r + e_r
            corners = np.maximum(np.maximum(rl * lo, rl * hi), np.maximum(rh * lo, rh * hi))
            dual = y * h
            total = dual.sum(axis=1) + corners.sum(axis=1)
            err = 4 * gamma(m + n + 2) * (np.abs(dual).sum(axis=1) + np.abs(corners).sum(axis=1)) \
                + 4 * (m + n + 2) * ETA
            bound = np.nextafter(total + err, np.inf)
        out[idx] = np.where(np.isfinite(bound), bound, np.inf)
    return out


def maximize(lps: Sequence[LP]) -> list[Solution]:
    """Solve every LP (one HiGHS call for all when it can) with a rigorous bound each."""
    if not lps:
        return []
    sols = _solve_blocks(lps)
    if sols is None:
        sols = [_solve_blocks([lp]) or [(math.nan, None, np.zeros(len(lp.h)))]
                for lp in lps]
        sols = [s[0] for s in sols]  # type: ignore[index]
    bounds = upper_bounds(lps, [y for _, _, y in sols])
    return [Solution(float(b), value, x, y)
            for b, (value, x, y) in zip(bounds, sols, strict=True)]


def _solve_blocks(lps: Sequence[LP]) -> list[tuple[float, np.ndarray | None, np.ndarray]] | None:
    """HiGHS on the block-diagonal LP; None unless it ends optimal."""
    c = np.concatenate([lp.c for lp in lps])
    if not np.isfinite(c).all() or not all(np.isfinite(lp.h).all() for lp in lps):
        return None
    rows, cols, vals = [], [], []
    row = col = 0
    for lp in lps:
        r, k = np.nonzero(lp.G)
        rows.append(r + row)
        cols.append(k + col)
        vals.append(lp.G[r, k])
        row, col = row + lp.G.shape[0], col + lp.G.shape[1]
    A = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(row, col))
    model = highspy.HighsLp()
    model.num_col_, model.num_row_ = col, row
    model.col_cost_ = -c  # minimize -cᵀz
    model.col_lower_ = np.concatenate([lp.lo for lp in lps])
    model.col_upper_ = np.concatenate([lp.hi for lp in lps])
    model.row_lower_ = np.full(row, -highspy.kHighsInf)
    model.row_upper_ = np.concatenate([lp.h for lp in lps])
    model.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    model.a_matrix_.start_ = A.indptr
    model.a_matrix_.index_ = A.indices
    model.a_matrix_.value_ = A.data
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
    out = []
    col = row = 0
    for lp in lps:
        n, m = len(lp.c), len(lp.h)
        x = x_all[col:col + n]
        out.append((float(lp.c @ x), x, y_all[row:row + m]))
        col, row = col + n, row + m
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
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()) or \
            max(np.abs(lo).max(initial=0.0), np.abs(hi).max(initial=0.0)) > BIG:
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
    return SlackLP(LP(c, np.column_stack([Gs, scale]), hs, np.append(lo, s_lo),
                      np.append(hi, 1.0)), n)
