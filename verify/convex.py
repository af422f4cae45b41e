"""L1 / L2 minimal perturbations: one convex program per leaf region, solved with cvxpy.

Within a leaf the output is affine, so "leave [a, b] from this leaf" is one half-space
intersected with the leaf's float box: min ‖x − x0‖₁ is an LP, min ‖x − x0‖₂ an SOCP.
Leaves are visited in order of their L∞ distance from x0 (a lower bound on both norms) and
skipped once that exceeds the best radius found. cvxpy's answer is accurate to its solver's
tolerance, not exact: the witness it gives is pushed just past the boundary if needed and
replayed on the reference evaluator, and the radius reported is that witness's distance.
cvxpy is imported here only, on first use (it takes about a second to import).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from icct.ir import Policy, evaluate, leaf_index

from .ranges import vertices

if TYPE_CHECKING:
    from .regions import Regions
    from .robustness import Perturbation, _Query

_PUSH = (0.0, 1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-2)  # steps toward the extreme vertex


def _solve(x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, movable: np.ndarray,
           c: np.ndarray, rhs: float, norm: str, width: np.ndarray | None) -> np.ndarray | None:
    """argmin ‖(x − x0) / width‖ subject to lo <= x <= hi, c·x >= rhs, fixed inputs at x0
    (``width`` None: in input units)."""
    import cvxpy as cp

    n = len(x0)
    x = cp.Variable(n)
    constraints = [x >= lo, x <= hi, c @ x >= rhs]
    if not movable.all():
        fixed = np.flatnonzero(~movable)
        constraints.append(x[fixed] == x0[fixed])
    move = x - x0 if width is None else cp.multiply(1.0 / width, x - x0)
    objective = cp.Minimize(cp.norm(move, 1 if norm == "1" else 2))
    problem = cp.Problem(objective, constraints)
    try:
        problem.solve()
    except cp.error.SolverError:
        return None
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or x.value is None:
        return None
    # the solver meets equalities only to its tolerance: fixed inputs are put back exactly
    return np.where(movable, np.clip(np.asarray(x.value, dtype=np.float64), lo, hi), x0)


def _distance(a: np.ndarray, b: np.ndarray, norm: str, width: np.ndarray | None) -> float:
    """‖a − b‖ without underflow (a subnormal step squared is 0): fsum / hypot; weighted
    by ``width``, exactly (see ``weighted_distance``)."""
    if width is not None:
        from .robustness import weighted_distance

        return weighted_distance(a, b, width, norm)
    d = np.abs(a - b).tolist()
    return math.fsum(d) if norm == "1" else math.hypot(*d)


def min_perturbation_convex(policy: Policy, reg: Regions, q: _Query, x0: np.ndarray,
                            norm: str) -> Perturbation:
    from .robustness import Perturbation, _method, _outside

    method = _method(norm)
    width = None if q.scale == "units" else q.width
    gap = np.where(q.movable, np.maximum(np.maximum(reg.lo - x0, x0 - reg.hi), 0.0), 0.0)
    if width is not None:
        gap = gap / width
    lower = gap.max(axis=1) if len(reg) else np.zeros(0)
    fixed_ok = (q.movable | ((reg.lo <= x0) & (x0 <= reg.hi))).all(axis=1)
    best: tuple[float, np.ndarray, int, float] | None = None
    for sign, threshold in ((1.0, q.above), (-1.0, q.below)):
        if threshold is None:
            continue
        extreme, _ = vertices(reg, q.output, sign > 0)
        extreme = np.where(q.movable, extreme, x0)
        values = evaluate(policy, extreme)[:, q.output] if len(reg) else np.zeros(0)
        feasible = fixed_ok & _outside(q, values)
        for r in np.argsort(lower, kind="stable"):
            if not feasible[r] or (best is not None and lower[r] > best[0]):
                continue
            c = sign * reg.coef[r, q.output]
            rhs = sign * threshold - sign * reg.bias[r, q.output]
            nearest = np.where(q.movable, np.clip(x0, reg.lo[r], reg.hi[r]), x0)
            worst = np.where(c > 0, reg.lo[r], np.where(c < 0, reg.hi[r], 0.0))
            if float(c @ np.where(q.movable, worst, x0)) >= rhs:
                x = nearest  # the whole leaf box is outside the range: the box's nearest point
            elif np.any(c[q.movable] != 0):
                # scaled to a largest coefficient of 1: the solver's tolerances are absolute,
                # and would take c·x >= rhs with tiny c as already met
                scale = float(np.max(np.abs(c[q.movable])))
                x = _solve(x0, reg.lo[r], reg.hi[r], q.movable, c / scale, rhs / scale, norm,
                           width)
            else:  # a constant in the movable inputs
                x = nearest
            if x is None:
                x = extreme[r]
            for step in _PUSH:
                candidate = x + step * (extreme[r] - x)
                y = float(evaluate(policy, candidate)[q.output])
                if _outside(q, np.array([y]))[0] and leaf_index(policy, candidate) == reg.leaf[r]:
                    break
            else:
                candidate = extreme[r]
                y = float(evaluate(policy, candidate)[q.output])
            radius = _distance(candidate, x0, norm, width)
            if best is None or radius < best[0] or (radius == best[0] and reg.leaf[r] < best[2]):
                best = (radius, candidate, int(reg.leaf[r]), y)
    if best is None:
        return Perturbation(None, None, None, None, norm, method, q.scale)
    radius, witness, leaf, value = best
    return Perturbation(radius, tuple(float(v) for v in witness), leaf, value, norm, method,
                        q.scale)
