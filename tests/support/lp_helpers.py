"""An independent exact LP for tests: vertex enumeration in Fractions (a few variables).

max cᵀz s.t. G z ≤ h, lo ≤ z ≤ hi (finite box, so the feasible set is a polytope and, when
non-empty, its maximum is attained at a vertex: n linearly independent tight constraints).
Nothing here imports verify.
"""

from __future__ import annotations

import itertools
from fractions import Fraction

import numpy as np

Matrix = list[list[Fraction]]


def _solve(A: Matrix, b: list[Fraction]) -> list[Fraction] | None:
    """The unique solution of the square system A z = b (Gauss–Jordan), or None."""
    n = len(A)
    M = [[*row, b[i]] for i, row in enumerate(A)]
    for col in range(n):
        pivot = next((r for r in range(col, n) if M[r][col] != 0), None)
        if pivot is None:
            return None
        M[col], M[pivot] = M[pivot], M[col]
        p = M[col][col]
        M[col] = [v / p for v in M[col]]
        for r in range(n):
            if r != col and M[r][col] != 0:
                f = M[r][col]
                M[r] = [a - f * b_ for a, b_ in zip(M[r], M[col], strict=True)]
    return [M[r][n] for r in range(n)]


def exact_max(
    c: np.ndarray, G: np.ndarray, h: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> Fraction | None:
    """The exact optimum (None when infeasible), every float taken as its exact value."""
    n = len(c)
    rows: Matrix = [[Fraction(float(v)) for v in g] for g in G]
    rhs = [Fraction(float(v)) for v in h]
    for i in range(n):
        e = [Fraction(0)] * n
        e[i] = Fraction(1)
        rows.append(e)
        rhs.append(Fraction(float(hi[i])))
        rows.append([-v for v in e])
        rhs.append(-Fraction(float(lo[i])))
    cq = [Fraction(float(v)) for v in c]
    best: Fraction | None = None
    for idx in itertools.combinations(range(len(rows)), n):
        z = _solve([rows[k] for k in idx], [rhs[k] for k in idx])
        if z is None:
            continue
        if all(
            sum((a * v for a, v in zip(row, z, strict=True)), Fraction(0)) <= r
            for row, r in zip(rows, rhs, strict=True)
        ):
            value = sum((a * v for a, v in zip(cq, z, strict=True)), Fraction(0))
            best = value if best is None else max(best, value)
    return best


def exact_bound(
    c: np.ndarray, G: np.ndarray, h: np.ndarray, lo: np.ndarray, hi: np.ndarray, y: np.ndarray
) -> Fraction:
    """yᵀh + max over the box of (c − Gᵀy)ᵀz, in exact arithmetic (y clipped to ≥ 0)."""
    yq = [Fraction(float(v)) if v > 0 else Fraction(0) for v in y]
    total = sum((a * Fraction(float(b)) for a, b in zip(yq, h, strict=True)), Fraction(0))
    for i in range(len(c)):
        r = Fraction(float(c[i])) - sum(
            (Fraction(float(G[k, i])) * yq[k] for k in range(len(yq))), Fraction(0)
        )
        total += max(r * Fraction(float(lo[i])), r * Fraction(float(hi[i])))
    return total
