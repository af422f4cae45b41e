"""Independent reference computations for the ``verify`` cross-checks.

Nothing here imports ``verify``: the leaf regions are rebuilt by a separate top-down walk
over the tree (float64 bounds of every leaf, with the open ends remembered), the transforms
are inverted in real arithmetic (atanh for tanh_affine), and the per-leaf optimal
perturbations are computed by methods unrelated to the code under test (a cvxpy LP for L∞,
a fractional-knapsack greedy for L1, the KKT projection for L2). Only the reference
evaluator of ``icct.ir`` is trusted.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import sys
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
from hypothesis import strategies as st

from icct.ir import ConstantLeaf, LinearLeaf, Policy, Split, Transform
from tests.support.strategies import policies

DBL_MAX = sys.float_info.max
EPS = sys.float_info.epsilon
FINITE_ENDS = [-3.0, -2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 3.0]
LOWS = [-3.0, -2.0, -1.0, -0.5, 0.0]
HIGHS = [0.0, 0.5, 1.0, 2.0, 3.0]


# ---------------------------------------------------------------------------------------
# Strategies


@st.composite
def continuous_policies(
    draw: st.DrawFn, max_depth: int = 5, max_inputs: int = 6, bounded: bool = False
) -> Policy:
    """A continuous ``tests.support.strategies.policies()`` tree with its domain redrawn to be
    mostly bounded and wide enough for several leaves: each end keeps its value or is
    replaced by one of ``LOWS``/``HIGHS``; an unbounded end stays unbounded with
    probability 0.2 (never if ``bounded``). Trees reaching a single constant leaf are
    redrawn (up to five times)."""
    for _ in range(5):  # mostly skip trees whose output is one constant on the domain
        policy = draw(policies(discrete=False, max_depth=max_depth, max_inputs=max_inputs))
        policy = _redraw_domain(draw, policy, bounded)
        boxes = leaf_float_boxes(policy)
        if len(boxes) > 1 or any(isinstance(policy.nodes[k], LinearLeaf) for k in boxes):
            break
    return policy


def _redraw_domain(draw: st.DrawFn, policy: Policy, bounded: bool) -> Policy:
    def end(orig: float | None, choices: list[float]) -> float | None:
        k = draw(st.integers(0, 9))
        if orig is None and not bounded and k < 2:
            return None
        if orig is not None and k >= 6:
            return orig
        return draw(st.sampled_from(choices))

    inputs = []
    for inp in policy.inputs:
        low, high = end(inp.low, LOWS), end(inp.high, HIGHS)
        if low is not None and high is not None and low > high:
            low, high = high, low
        inputs.append(dataclasses.replace(inp, low=low, high=high))
    return policy.replace(inputs=inputs)


@st.composite
def sub_boxes(draw: st.DrawFn, policy: Policy) -> dict[str, tuple[float | None, float | None]]:
    """A random ``box={name: (lo, hi)}`` argument (closed; None = unbounded side). It may
    miss the declared domain."""
    ends = st.none() | st.sampled_from(FINITE_ENDS) | st.floats(-3, 3, allow_nan=False)
    box = {}
    for inp in policy.inputs:
        if draw(st.integers(0, 9)) < 6:
            lo, hi = draw(ends), draw(ends)
            if lo is not None and hi is not None and lo > hi:
                lo, hi = hi, lo
            box[inp.name] = (lo, hi)
    return box


# ---------------------------------------------------------------------------------------
# Leaf regions, rebuilt independently of icct.ir.leaf_boxes and verify.regions


@dataclass(frozen=True)
class FloatBox:
    """The float64 inputs reaching one leaf: every double in [lo, hi] per coordinate.

    ``open_lo``/``open_hi``: that end comes from a strict finite split end (so in real
    arithmetic it is a supremum/infimum, not attained)."""

    lo: np.ndarray
    hi: np.ndarray
    open_lo: np.ndarray
    open_hi: np.ndarray


def region(policy: Policy, box: dict | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """Float bounds of the declared domain ∩ ``box``; None when they hold no double."""
    n = len(policy.inputs)
    lo, hi = np.full(n, -DBL_MAX), np.full(n, DBL_MAX)
    for i, inp in enumerate(policy.inputs):
        if inp.low is not None:
            lo[i] = inp.low
        if inp.high is not None:
            hi[i] = inp.high
    for name, (blo, bhi) in (box or {}).items():
        i = policy.input_names.index(name)
        if blo is not None:
            lo[i] = max(lo[i], blo)
        if bhi is not None:
            hi[i] = min(hi[i], bhi)
    if not (lo <= hi).all():
        return None
    return lo, hi


def leaf_float_boxes(policy: Policy, box: dict | None = None) -> dict[int, FloatBox]:
    """Every leaf some double of domain ∩ box reaches, with its float bounds. A split
    ``x <= t`` leaves ``hi = t`` on its true side and ``lo = nextafter(t, +inf)`` (open) on
    its false side; ``x < t`` leaves ``hi = nextafter(t, -inf)`` (open) and ``lo = t``."""
    reg = region(policy, box)
    if reg is None:
        return {}
    n = len(policy.inputs)
    out: dict[int, FloatBox] = {}

    def walk(
        node_id: int, lo: np.ndarray, hi: np.ndarray, olo: np.ndarray, ohi: np.ndarray
    ) -> None:
        if not (lo <= hi).all():
            return
        node = policy.nodes[node_id]
        if not isinstance(node, Split):
            out[node_id] = FloatBox(lo, hi, olo, ohi)
            return
        f, t = node.feature, node.threshold
        if node.op == "<=":
            t_hi, t_hi_open, t_lo, t_lo_open = t, False, math.nextafter(t, math.inf), True
        else:
            t_hi, t_hi_open, t_lo, t_lo_open = math.nextafter(t, -math.inf), True, t, False
        lo_t, hi_t, ohi_t = lo.copy(), hi.copy(), ohi.copy()
        if t_hi < hi_t[f]:
            hi_t[f], ohi_t[f] = t_hi, t_hi_open
        walk(node.true, lo_t, hi_t, olo.copy(), ohi_t)
        lo_f, hi_f, olo_f = lo.copy(), hi.copy(), olo.copy()
        if t_lo > lo_f[f]:
            lo_f[f], olo_f[f] = t_lo, t_lo_open
        walk(node.false, lo_f, hi_f, olo_f, ohi.copy())

    walk(0, reg[0].copy(), reg[1].copy(), np.zeros(n, bool), np.zeros(n, bool))
    return dict(sorted(out.items()))


def leaf_affine(policy: Policy, leaf: int, j: int) -> tuple[float, np.ndarray]:
    """Leaf value of output j as bias + coef·x (dense coefficients)."""
    node = policy.nodes[leaf]
    coef = np.zeros(len(policy.inputs))
    if isinstance(node, ConstantLeaf):
        return float(node.values[j]), coef
    assert isinstance(node, LinearLeaf)
    out = node.outputs[j]
    for term in out.terms:
        coef[term.feature] = term.coef
    return float(out.bias), coef


def vertices(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """All vertices of the box [lo, hi] (deduplicated per coordinate)."""
    ends = [sorted({float(a), float(b)}) for a, b in zip(lo, hi, strict=True)]
    return np.array(list(itertools.product(*ends)), dtype=np.float64).reshape(-1, len(lo))


def uniform_in(
    lo: np.ndarray, hi: np.ndarray, rng: np.random.Generator, count: int, clip: float = 4.0
) -> np.ndarray:
    """Random doubles in [lo, hi], unbounded (±DBL_MAX) sides clipped to ±``clip`` when
    that leaves something (else the end itself); ends over-represented."""
    a = np.where(lo <= -DBL_MAX, np.minimum(-clip, hi), lo)
    b = np.where(hi >= DBL_MAX, np.maximum(clip, a), hi)
    with np.errstate(over="ignore", invalid="ignore"):
        X = a + (b - a) * rng.random((count, len(lo)))
    pick = rng.random(X.shape)
    X = np.where(pick < 0.05, a, np.where(pick > 0.95, b, X))
    return np.clip(X, lo, hi)


def inside(X: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return ((lo <= X) & (hi >= X)).all(axis=1)


# ---------------------------------------------------------------------------------------
# Transforms inverted in real arithmetic


def _atanh(s: float) -> float:
    if s <= -1.0:
        return -math.inf
    if s >= 1.0:
        return math.inf
    return math.atanh(s)


def crossing(transform: Transform, bound: float, above: bool) -> tuple[float, float] | None:
    """Where the deployed output crosses ``bound``, in sign-adjusted leaf-value units
    (v = u to go above ``bound``, v = −u to go below it).

    None: no leaf value (finite) puts the deployed output past ``bound``. Otherwise
    (lo, hi) with lo <= hi: every v >= hi surely puts the float64 output past the bound,
    no v < lo does (lo may be -inf: maybe everywhere; hi may be +inf: surely nowhere).

    identity and clip are exact: past ``b`` means u > b, i.e. u >= nextafter(b). For
    tanh_affine y = low + (tanh(u) + 1)(high − low)/2 the real inverse is atanh; the float
    evaluation may be off by a few ulps of the output scale, so the bracket is widened by
    that much, which makes it wide (up to infinite) right at the saturation of tanh, where
    the inverse is ill-conditioned: comparisons there are deliberately loose.
    """
    b = float(bound)
    if transform.kind in ("identity", "clip"):
        if transform.kind == "clip":
            low, high = float(transform.low), float(transform.high)  # type: ignore[arg-type]
            if (b >= high) if above else (b <= low):
                return None
            if (b < low) if above else (b > high):
                return -math.inf, -math.inf
        v = b if above else -b
        return v, math.nextafter(v, math.inf)
    low, high = float(transform.low), float(transform.high)  # type: ignore[arg-type]
    width = high - low
    err = 16 * EPS * (abs(low) + abs(high) + abs(b)) + 1e-300

    def sigma(y: float) -> float:  # tanh(u) at which the real output equals y
        return float(2 * (Fraction(y) - Fraction(low)) / Fraction(width) - 1)

    if above:
        sure, maybe = sigma(b + err), sigma(b - err)
        if maybe >= 1.0:
            return None
        lo, hi = _atanh(maybe), _atanh(sure)
    else:
        sure, maybe = sigma(b - err), sigma(b + err)
        if maybe <= -1.0:
            return None
        lo, hi = -_atanh(maybe), -_atanh(sure)

    def widen(v: float, step: float) -> float:  # absorbs the rounding of atanh
        return v + step * (1 + abs(v)) if math.isfinite(v) else v

    return widen(lo, -1e-12), widen(hi, 1e-12)


# ---------------------------------------------------------------------------------------
# Per-leaf optimal perturbations, real arithmetic


_LP_CACHE: dict[int, tuple] = {}


def _linf_problem(n: int) -> tuple:
    import cvxpy as cp

    if n not in _LP_CACHE:
        x, t = cp.Variable(n), cp.Variable()
        lo, hi, c, x0, w = (cp.Parameter(n) for _ in range(5))
        rhs = cp.Parameter()
        problem = cp.Problem(
            cp.Minimize(t),
            [
                x >= lo,
                x <= hi,
                x - x0 <= cp.multiply(w, t),
                x0 - x <= cp.multiply(w, t),
                c @ x >= rhs,
            ],
        )
        _LP_CACHE[n] = (problem, t, lo, hi, c, x0, w, rhs)
    return _LP_CACHE[n]


def linf_lp(
    x0: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    c: np.ndarray,
    rhs: float,
    width: np.ndarray | None = None,
) -> float:
    """min t s.t. |x − x0| <= t·width (elementwise; width 1 unless given, positive),
    lo <= x <= hi, c·x >= rhs (a cvxpy LP, HiGHS simplex); inf when infeasible. Fixed
    inputs are given as lo = hi = x0. Bounds must be finite. c = 0: feasible (at the
    distance to the box) iff 0 >= rhs."""
    import cvxpy as cp

    w = np.ones_like(x0) if width is None else np.asarray(width, dtype=np.float64)
    scale = float(np.abs(c).max())
    if scale == 0 or rhs == -math.inf:
        return box_distance(x0, lo, hi, np.inf, w) if rhs <= 0 else math.inf
    # Scaled so that the solver's absolute feasibility tolerance means the same for every
    # leaf (1e-162·x >= 1e-15 must not pass as "feasible within 1e-10").
    c, rhs = c / scale, rhs / scale
    if rhs > float(c @ np.where(c > 0, hi, lo)):
        return math.inf  # beyond the leaf's largest value (HiGHS reads |rhs| >= 1e20 as inf)
    if rhs <= float(c @ np.where(c > 0, lo, hi)):
        return box_distance(x0, lo, hi, np.inf, w)  # met everywhere in the leaf
    problem, t, p_lo, p_hi, p_c, p_x0, p_w, p_rhs = _linf_problem(len(x0))
    p_lo.value, p_hi.value, p_c.value, p_x0.value, p_w.value = lo, hi, c, x0, w
    p_rhs.value = rhs
    # no warm start: HiGHS started from the previous leaf's basis fails now and then
    problem.solve(
        solver=cp.HIGHS,
        warm_start=False,
        primal_feasibility_tolerance=1e-10,
        dual_feasibility_tolerance=1e-10,
    )
    if problem.status == cp.INFEASIBLE:
        return math.inf
    assert problem.status == cp.OPTIMAL, problem.status
    return max(0.0, float(t.value))


def norm_of(v: np.ndarray, order: float) -> float:
    """‖v‖ without overflow or underflow in the squares (np.linalg.norm gives 0.0 for
    [1e-200]): math.hypot for L2, math.fsum for L1."""
    a = [abs(float(e)) for e in np.ravel(v)]
    if order == np.inf:
        return max(a, default=0.0)
    return math.fsum(a) if order == 1 else math.hypot(*a)


def box_distance(
    x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, norm: float, width: np.ndarray | None = None
) -> float:
    """‖gap / width‖ from x0 to the box (width 1 unless given)."""
    gap = np.maximum(np.maximum(lo - x0, x0 - hi), 0.0)
    return norm_of(gap if width is None else gap / width, norm)


def l1_greedy(x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, c: np.ndarray, rhs: float) -> float:
    """min ‖x − x0‖₁ s.t. lo <= x <= hi, c·x >= rhs, exactly (real arithmetic, up to
    rounding): first the forced move onto the box, then a fractional knapsack that moves
    the coordinates in decreasing order of |c_i| (output per unit of distance)."""
    p = np.clip(x0, lo, hi)
    cost = float(np.abs(p - x0).sum())
    if rhs == -math.inf:
        return cost
    need = rhs - float(c @ p)
    if need <= 0:
        return cost
    room = np.where(c > 0, hi - p, np.where(c < 0, p - lo, 0.0))
    for i in np.argsort(-np.abs(c), kind="stable"):
        if c[i] == 0 or need <= 0:
            break
        gain = abs(c[i]) * room[i]
        if gain >= need:
            return cost + need / abs(c[i])
        cost += room[i]
        need -= gain
    return math.inf


def l2_projection(
    x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, c: np.ndarray, rhs: float
) -> float:
    """min ‖x − x0‖₂ s.t. lo <= x <= hi, c·x >= rhs: by KKT the minimizer is
    clip(x0 + λc, lo, hi) for the smallest λ >= 0 meeting c·x >= rhs (c·x is
    non-decreasing in λ), found by bisection."""

    def at(lam: float) -> np.ndarray:
        return np.clip(x0 + lam * c, lo, hi)

    if rhs == -math.inf or c @ at(0.0) >= rhs:
        return norm_of(at(0.0) - x0, 2)
    moving = c != 0
    if not moving.any():
        return math.inf
    sat = np.where(c > 0, hi - x0, lo - x0)[moving] / c[moving]
    top = float(max(sat.max(), 0.0)) * (1 + 1e-12) + 1e-300
    if c @ at(top) < rhs:
        return math.inf
    a, b = 0.0, top
    for _ in range(200):
        mid = (a + b) / 2
        if mid in (a, b):
            break
        if c @ at(mid) >= rhs:
            b = mid
        else:
            a = mid
    return norm_of(at(b) - x0, 2)


def exact_distance(a: np.ndarray, b: np.ndarray) -> Fraction:
    """max |a_i − b_i|, exactly."""
    return max(
        (abs(Fraction(float(u)) - Fraction(float(v))) for u, v in zip(a, b, strict=True)),
        default=Fraction(0),
    )


def distance(a: np.ndarray, b: np.ndarray, order: float) -> float:
    """‖a − b‖ from the exact differences (within an ulp or two of the real norm)."""
    diffs = [float(Fraction(float(u)) - Fraction(float(v))) for u, v in zip(a, b, strict=True)]
    return norm_of(np.array(diffs), order)


def ball_inward(x0: np.ndarray, r: float, shrink: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Doubles bounding the L∞ ball of radius r·(1 − shrink) (exact rational) around x0 from
    inside: the smallest and largest doubles at real distance <= r·(1 − shrink) from x0."""
    lo, hi = np.empty_like(x0), np.empty_like(x0)
    R = Fraction(r) * (1 - Fraction(shrink))
    for i, v in enumerate(x0.tolist()):
        top, bottom = Fraction(v) + R, Fraction(v) - R
        up, down = float(top), float(bottom)  # correctly rounded: at most one step off
        if Fraction(up) > top:
            up = math.nextafter(up, -math.inf)
        if Fraction(down) < bottom:
            down = math.nextafter(down, math.inf)
        lo[i], hi[i] = down, up
    return lo, hi
