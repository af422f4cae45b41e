"""L1 / L2 minimal perturbations: one convex program per leaf region, solved with cvxpy,
each answer checked by a dual bound.

Within a leaf the output is affine, so "leave [a, b] from this leaf" is one half-space
intersected with the leaf's float box: min ‖x − x0‖₁ is an LP, min ‖x − x0‖₂ an SOCP.
The program is posed in the move of the movable inputs only, z = (x − x0) / width: the
fixed inputs are constants folded into the half-space's right-hand side (as equality
constraints their coefficients, which can dwarf the movable ones by 1e35, wreck the
solver's tolerances), and the coefficients are scaled to a largest of 1 (the tolerances
are absolute). Leaves are visited in order of their L∞ distance from x0 (a lower bound on
both norms) and skipped once that exceeds the best radius found.

cvxpy's answer is accurate to its solver's tolerance, not exact, so nothing rests on it
unchecked: the solver's point is moved toward the leaf's extreme vertex until the
reference evaluator puts it outside the range, then back toward the box's nearest point
as far as it stays outside (bisections; the solver may overshoot by its tolerance), the
radius reported is that witness's distance, and the program is solved in units of a
radius (the extreme vertex's, then the best found) so that its absolute tolerances are
relative ones. The half-space's dual multiplier gives, by weak duality, a lower bound on
every float64 input's distance in that leaf (the half-space relaxed by the rounding the
float64 leaf sum can make). A leaf whose witness is not within ``_TOL`` of its bound is
solved again with tighter tolerances and other solvers; if the answer is still not
certified, the result says so (``Perturbation.lower`` below the radius, and the method).
cvxpy is imported here only, on first use (it takes about a second to import).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from icct.ir import Policy, evaluate, leaf_index

from .perturbation import Perturbation, Query, method_text, outside, weighted_distance
from .ranges import vertices

if TYPE_CHECKING:
    from .regions import Regions

_TOL = 1e-7  # relative gap between a witness's radius and the dual bound taken as minimal
_EPS = float(np.finfo(np.float64).eps)
_BISECT = 64  # halvings of the step from the solver's point toward the extreme vertex


def _attempts(norm: str) -> list[dict[str, Any]]:
    """cvxpy solve() arguments tried in turn until a leaf's answer is certified."""
    import cvxpy as cp

    tight = {
        "solver": cp.CLARABEL,
        "tol_gap_abs": 1e-13,
        "tol_gap_rel": 1e-13,
        "tol_feas": 1e-13,
        "max_iter": 500,
    }
    extra = [{"solver": cp.HIGHS}] if norm == "1" else []
    return [{}, tight, *extra]


def _solve(
    lz: np.ndarray, hz: np.ndarray, cz: np.ndarray, rhs: float, norm: str, options: dict[str, Any]
) -> tuple[np.ndarray, float] | None:
    """argmin ‖z‖ subject to lz <= z <= hz (infinite ends: no bound), cz·z >= rhs, and the
    half-space's dual multiplier; None when the solver fails."""
    import cvxpy as cp

    z = cp.Variable(len(cz))
    half = cz @ z >= rhs
    constraints = [half]
    for ends, keep in ((lz, lambda v: z[v] >= lz[v]), (hz, lambda v: z[v] <= hz[v])):
        finite = np.flatnonzero(np.isfinite(ends))
        if finite.size:
            constraints.append(keep(finite))
    problem = cp.Problem(cp.Minimize(cp.norm(z, 1 if norm == "1" else 2)), constraints)
    try:
        problem.solve(**options)
    except (cp.error.SolverError, ValueError):  # ValueError: cvxpy cannot unpack the status
        return None
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or z.value is None:
        return None
    lam = half.dual_value
    lam = 0.0 if lam is None else float(np.ravel(lam)[0])
    return np.asarray(z.value, dtype=np.float64), lam if math.isfinite(lam) and lam > 0 else 0.0


def _dual_bound(
    lz: np.ndarray, hz: np.ndarray, cz: np.ndarray, rhs: float, lam: float, norm: str, size: float
) -> float:
    """A lower bound on min ‖z‖ over lz <= z <= hz, cz·z >= rhs, from weak duality with the
    multiplier ``lam`` >= 0 (any value gives a bound; the solver's gives a tight one).

    L1: max(0, lam·rhs + Σ min over [lz_i, hz_i] of |z_i| − lam·cz_i·z_i), a convex piecewise
    linear term whose minimum is at an end or at 0. L2: the squared problem in units of
    ``size`` (the solver's radius, so that nothing underflows), y = z / size, whose
    multiplier is then ``lam`` too: ½‖y‖² >= mu·rhs/size + Σ min (½ y_i² − mu·cz_i·y_i),
    attained at clip(mu·cz_i); the bound is size·sqrt(2·that)."""
    with np.errstate(over="ignore", invalid="ignore", under="ignore"):
        if norm == "1":
            terms = np.full(len(cz), np.inf)
            for v in (lz, hz, np.clip(0.0, lz, hz)):
                finite = np.isfinite(v)
                val = np.abs(v) * (1.0 - lam * cz * np.sign(v))
                terms = np.where(finite, np.minimum(terms, val), terms)
            # an infinite end: the term falls without bound if the slope points that way
            falls = (~np.isfinite(hz) & (lam * cz > 1.0)) | (~np.isfinite(lz) & (lam * cz < -1.0))
            if falls.any() or np.isnan(terms).any():
                return 0.0
            g = math.fsum([lam * rhs, *terms.tolist()])
            return g if math.isfinite(g) and g > 0 else 0.0
        s = size if size > 0 else 1.0
        ly, hy = lz / s, hz / s
        y = np.clip(lam * cz, ly, hy)
        terms = 0.5 * y * y - lam * cz * y
        g = math.fsum([lam * (rhs / s), *terms.tolist()])
    return s * math.sqrt(2.0 * g) if math.isfinite(g) and g > 0 else 0.0


def _distance(a: np.ndarray, b: np.ndarray, norm: str, width: np.ndarray | None) -> float:
    """‖a − b‖ without underflow (a subnormal step squared is 0): fsum / hypot; weighted
    by ``width``, exactly (see ``weighted_distance``)."""
    if width is not None:
        return weighted_distance(a, b, width, norm)
    d = np.abs(a - b).tolist()
    return math.fsum(d) if norm == "1" else math.hypot(*d)


def _leaves_at(policy: Policy, q: Query, leaf: int, x: np.ndarray) -> bool:
    """Whether the reference evaluator puts ``x`` outside the range, in ``leaf``."""

    y = evaluate(policy, x)[q.output]
    return bool(outside(q, np.array([y]))[0]) and leaf_index(policy, x) == leaf


def _first_outside(
    policy: Policy,
    q: Query,
    leaf: int,
    x: np.ndarray,
    extreme: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
) -> tuple[np.ndarray, float]:
    """The point nearest ``x`` on the segment to ``extreme`` (which is outside the range, in
    the leaf) that the reference evaluator puts outside the range in the leaf (bisection
    over the step; the output along the segment is monotone up to rounding), and its
    deployed output."""

    def at(s: float) -> tuple[np.ndarray, float, bool]:
        point = np.clip(x + s * (extreme - x), lo, hi) if s < 1.0 else extreme
        y = float(evaluate(policy, point)[q.output])
        return point, y, bool(outside(q, np.array([y]))[0]) and leaf_index(policy, point) == leaf

    point, y, bad = at(0.0)
    if bad:
        return point, y
    s_in, s_out = 0.0, 1.0
    best = at(1.0)
    for _ in range(_BISECT):
        mid = 0.5 * (s_in + s_out)
        if mid in (s_in, s_out):
            break
        found = at(mid)
        if found[2]:
            s_out, best = mid, found
        else:
            s_in = mid
    return best[0], best[1]


def min_perturbation_convex(
    policy: Policy, reg: Regions, q: Query, x0: np.ndarray, norm: str
) -> Perturbation:

    method = method_text(norm)
    width = None if q.scale == "units" else q.width
    mov = q.movable
    gap = np.where(mov, np.maximum(np.maximum(reg.lo - x0, x0 - reg.hi), 0.0), 0.0)
    gap = gap / q.width
    lower = gap.max(axis=1) if len(reg) else np.zeros(0)
    fixed_ok = (mov | ((reg.lo <= x0) & (x0 <= reg.hi))).all(axis=1)
    best: tuple[float, np.ndarray, int, float] | None = None
    bound = math.inf  # no float64 witness in a leaf visited so far is nearer than this
    for sign, threshold in ((1.0, q.above), (-1.0, q.below)):
        if threshold is None:
            continue
        extreme, _ = vertices(reg, q.output, sign > 0)
        extreme = np.where(mov, extreme, x0)
        values = evaluate(policy, extreme)[:, q.output] if len(reg) else np.zeros(0)
        # past this side's end (an extreme below a does not make the leaf go above b)
        end = q.high if sign > 0 else q.low
        assert end is not None  # Query sets above only with high, below only with low
        past = values > end if sign > 0 else values < end
        feasible = fixed_ok & (past | np.isnan(values))
        for r in np.argsort(lower, kind="stable"):
            if not feasible[r] or (best is not None and lower[r] > best[0]):
                continue
            c = sign * reg.coef[r, q.output]
            rhs = sign * threshold - sign * reg.bias[r, q.output]
            lo, hi = reg.lo[r], reg.hi[r]
            nearest = np.where(mov, np.clip(x0, lo, hi), x0)
            worst = np.where(c > 0, lo, np.where(c < 0, hi, 0.0))
            leaf = int(reg.leaf[r])
            solved = None
            if (
                float(c @ np.where(mov, worst, x0)) < rhs
                and np.any(c[mov] != 0)
                and not _leaves_at(policy, q, leaf, nearest)
            ):
                solved = _leaf_program(
                    policy,
                    q,
                    leaf,
                    x0,
                    lo,
                    hi,
                    c,
                    rhs,
                    extreme[r],
                    reg.bias[r, q.output],
                    norm,
                    width,
                    _distance(nearest, x0, norm, width),
                )
            if solved is None:
                # the whole reachable box is outside (or the leaf is constant in the movable
                # inputs): the box's nearest point, whose distance is the leaf's minimum
                # unless the replay has to move it
                candidate, y = _first_outside(policy, q, leaf, nearest, extreme[r], lo, hi)
                radius = _distance(candidate, x0, norm, width)
                leaf_bound = (
                    radius if (candidate == nearest).all() else _distance(nearest, x0, norm, width)
                )
            else:
                radius, candidate, y, leaf_bound = solved
            bound = min(bound, leaf_bound)
            if best is None or radius < best[0] or (radius == best[0] and leaf < best[2]):
                best = (radius, candidate, leaf, y)
    if best is None:
        return Perturbation(None, None, None, None, norm, method, q.scale)
    radius, witness, leaf, value = best
    lower_bound = min(bound, radius)
    if radius - lower_bound > _TOL * radius:
        method += (
            f"; NOT certified minimal: the smallest radius is only known to be >= {lower_bound!r}"
        )
    return Perturbation(
        radius,
        tuple(float(v) for v in witness),
        leaf,
        value,
        norm,
        method,
        q.scale,
        lower=lower_bound,
    )


def _leaf_program(
    policy: Policy,
    q: Query,
    leaf: int,
    x0: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    c: np.ndarray,
    rhs: float,
    extreme: np.ndarray,
    bias: float,
    norm: str,
    width: np.ndarray | None,
    box_distance: float,
) -> tuple[float, np.ndarray, float, float] | None:
    """One leaf's convex program, retried until its witness's radius is within ``_TOL`` of
    its lower bound (the larger of the dual bound and ``box_distance``, the distance to
    the leaf box): (radius, witness, deployed output, lower bound), or None when no
    solver gave a point."""
    m = np.flatnonzero(q.movable)
    w = q.width[m]
    nearest = np.where(q.movable, np.clip(x0, lo, hi), x0)
    with np.errstate(over="ignore", invalid="ignore"):
        lz, hz = (lo[m] - x0[m]) / w, (hi[m] - x0[m]) / w
    cz = c[m] * w  # the leaf value per unit of z
    scale = float(np.max(np.abs(cz)))
    cz = cz / scale
    # the half-space in z: c·x0 + Σ c_i w_i z_i >= rhs; slack for the float64 leaf sum's
    # rounding (relative to the magnitudes of its terms over the leaf box)
    rest = math.fsum([rhs, *(-(c * x0)).tolist()]) / scale
    reach = np.maximum(np.abs(lo), np.abs(hi))
    slack = (len(c) + 2) * _EPS * math.fsum([abs(bias), *(np.abs(c) * reach).tolist()]) / scale
    best: tuple[float, np.ndarray, float, float] | None = None
    # solved in units of a radius (the extreme vertex's distance, which is feasible, then
    # the best radius found), so that the solver's absolute tolerances are relative to it
    unit = _distance(extreme, x0, norm, width)
    for options in _attempts(norm):
        unit = unit if math.isfinite(unit) and unit > 0 else 1.0
        with np.errstate(over="ignore", invalid="ignore"):
            found = _solve(lz / unit, hz / unit, cz, rest / unit, norm, options)
        if found is None:
            continue
        z, lam = found  # the multiplier does not depend on the unit (cz is the same)
        z = z * unit
        x = x0.copy()
        x[m] = x0[m] + z * w
        x = np.where(q.movable, np.clip(x, lo, hi), x0)
        candidate, y = _first_outside(policy, q, leaf, x, extreme, lo, hi)
        # the solver may overshoot the boundary by its tolerance: back toward the box's
        # nearest point (which stays inside) as far as the output stays outside
        candidate, y = _first_outside(policy, q, leaf, nearest, candidate, lo, hi)
        radius = _distance(candidate, x0, norm, width)
        size = _distance(x, x0, norm, width)
        leaf_bound = min(
            radius, max(box_distance, _dual_bound(lz, hz, cz, rest - slack, lam, norm, size))
        )
        if best is None:
            best = (radius, candidate, y, leaf_bound)
        else:  # every radius found is attained, every bound holds: keep the best of each
            keep = best if best[0] <= radius else (radius, candidate, y, best[3])
            best = (*keep[:3], max(best[3], leaf_bound))
        if best[0] - best[3] <= _TOL * best[0]:
            break
        unit = best[0]
    return best
