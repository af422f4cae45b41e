"""Minimal adversarial perturbations (chapter 7.5, eq. 7.9-7.11, generalized to linear leaves).

Question: the smallest ‖λ‖ such that x + λ lies in the domain and the deployed output
leaves the allowed interval [a, b]; optionally only some features may move. With
``scale="domain"`` each input is measured as a fraction of its declared domain's width
(a weighted norm, ‖λ / width‖), so that inputs in different units count alike.

Per leaf (its float box [lo, hi]) and per direction (above b, below a):

- L∞, closed form. At radius t the reachable part of the leaf is the box
  [max(lo, x − t·w), min(hi, x + t·w)] (w = 1, or the domain widths), non-empty from t = d
  (the weighted L∞ distance from x to the leaf box). The output's extreme over it is at the
  vertex its coefficient signs pick, and as a function of t that extreme is concave,
  piecewise linear and non-decreasing, with a breakpoint where each coordinate hits its box
  end. Walking the breakpoints gives the exact real-arithmetic crossing t* — no solver. The
  deployed output at the vertex is then checked with the reference evaluator and t is
  bisected over the doubles around t*, so the witness is a float64 input the controller
  really maps outside [a, b], and the radius reported is that witness's exact (weighted)
  distance, rounded up to a double: the smallest double at least the distance of the
  nearest float64 input that leaves (float-exact; within rounding of t*). Weighted
  vertices are exact too: the last double within t·w of x (``_floor_add_mul``).
- L1 and L2: per leaf, a convex program (LP / SOCP) with cvxpy: min ‖x − x0‖ over the leaf
  box with the output's leaf function past the bound. Leaves are visited in order of
  their L∞ distance (a lower bound on both norms) and skipped once it exceeds the best
  radius found. Results are accurate to the solver tolerance, checked by each program's
  dual bound (``Perturbation.lower``; see ``verify.convex``); witnesses are replayed.

Whether a leaf can leave [a, b] at all is decided in float64 exactly: the deployed output
at the leaf's extreme vertex (see ``verify.ranges``).

Many points are answered in one pass over the leaves: the distance from every point to
every leaf box that can leave the range (chunks of points, to bound memory), then the
closed form only for the pairs no farther than the nearest leaf's crossing, and the
bisection over the doubles only for the pairs that can decide each point's answer: those
whose real crossing is within ``_TIE`` of the best, then every pair nearer than the float
radius found whose crossing, with the threshold lowered by the float64 leaf sum's largest
rounding, is not beyond it (a rounded sum can cross far from its real t*).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Literal

import numpy as np

from icct.ir import (
    Box,
    IRError,
    Policy,
    apply_transform,
    domain_box,
    evaluate,
    evaluate_in_leaves,
    evaluate_row_outputs,
    leaf_index,
)
from icct.ir.boxes import Bounds
from icct.ir.floats import DBL_MAX, float_down, float_up

from .nearest import Dense, Indexed, Near, hierarchy
from .perturbation import Perturbation, Query, method_text, outside
from .ranges import nan_free, nan_witness, vertices
from .regions import Regions, per_region, regions
from .rounding import first_above, last_below

Norm = Literal["inf", "1", "2"]
NORMS: tuple[str, ...] = ("inf", "1", "2")
SCALES: tuple[str, ...] = ("units", "domain")
Scale = Literal["units", "domain"] | Mapping[str, float]
_CHUNK_ELEMENTS = 1 << 21  # points × leaves (× inputs) per vectorized chunk
_BRACKET = 2.0**-46  # relative width around t* searched over the doubles
_GRID = 256  # most probes per bracket and round of that search
_GRID_ROWS = 1 << 14  # probes per round over all brackets
# from this many leaves and (points × leaves) pairs, the near leaves are found by the tree's
# boxes (measured: below, the matrix costs less than a descent level by level)
_INDEX_ROWS = 2048
_INDEX_PAIRS = 1 << 16
_INDEX_CHUNK = 4096  # points per chunk then
_REPLAY_ROWS = 64  # up to this many witnesses are replayed one Python float at a time
_TIE = 1e-9  # pairs whose crossing is within this (relative) of the best are bisected
_EPS = float(np.finfo(np.float64).eps)


def _query(
    policy: Policy,
    output: str | int,
    allowed: tuple[float | None, float | None],
    features: Sequence[str] | None,
    scale: Scale = "units",
) -> Query:
    if policy.is_discrete:
        raise IRError("min_perturbation bounds a continuous output; this policy is discrete")
    if isinstance(output, str):
        names = policy.output_names
        if output not in names:
            raise IRError(f"unknown output {output!r}; outputs: {', '.join(names)}")
        j = names.index(output)
    else:
        j = int(output)
        if not 0 <= j < len(policy.outputs):
            raise IRError(f"output index {j} out of range")
    try:
        a, b = allowed
    except (TypeError, ValueError):
        raise IRError(f"allowed must be a pair (low, high), got {allowed!r}") from None
    a = None if a is None else float(a)
    b = None if b is None else float(b)
    for end in (a, b):
        if end is not None and math.isnan(end):
            raise IRError("allowed range ends must not be NaN")
    if a is not None and b is not None and a > b:
        raise IRError(f"allowed range is empty: {a!r} > {b!r}")
    transform = policy.outputs[j].transform
    movable = np.ones(len(policy.inputs), dtype=bool)
    if features is not None:
        movable[:] = False
        for name in features:
            movable[policy.input_index(name)] = True
    width, name = _widths(policy, scale, movable)
    movable &= width > 0  # an input whose domain is one value cannot move ...
    width[width == 0] = 1.0  # ... so its unit never counts
    return Query(
        j,
        None if b is None else first_above(transform, b),
        None if a is None else last_below(transform, a),
        a,
        b,
        movable,
        width,
        name,
    )


def _widths(policy: Policy, scale: Scale, movable: np.ndarray) -> tuple[np.ndarray, str]:
    """The unit each input's change is measured in, and the scale's name."""
    n = len(policy.inputs)
    if isinstance(scale, str) and scale == "units":
        return np.ones(n), "units"
    if isinstance(scale, str) and scale == "domain":
        width = np.ones(n)
        for i, inp in enumerate(policy.inputs):
            if not movable[i]:
                continue
            if inp.low is None or inp.high is None:
                side = "below" if inp.low is None else "above"
                raise IRError(
                    f"scale 'domain' measures each input as a fraction of its "
                    f"declared domain, but input {inp.name!r} is unbounded {side}; "
                    "declare its low and high, or keep it fixed"
                )
            width[i] = inp.high - inp.low
            if not math.isfinite(width[i]):
                raise IRError(
                    f"scale 'domain': the domain width of input {inp.name!r} "
                    f"({inp.low!r} .. {inp.high!r}) overflows float64"
                )
        return width, "domain"
    if isinstance(scale, Mapping):
        width = np.ones(n)
        for name, value in scale.items():
            i = policy.input_index(name)
            try:
                v = float(value)
            except (TypeError, ValueError, OverflowError):
                v = math.nan
            if not (math.isfinite(v) and v > 0):
                raise IRError(
                    f"the scale of input {name!r} must be a positive finite number, got {value!r}"
                )
            width[i] = v
        return width, "custom"
    raise IRError(
        f"unknown scale {scale!r}; use one of: {', '.join(SCALES)} (or a mapping "
        "input name -> unit)"
    )


def _points(policy: Policy, X: Any) -> np.ndarray:
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != len(policy.inputs):
        raise IRError(f"expected points with {len(policy.inputs)} inputs, got shape {X.shape}")
    if not np.isfinite(X).all():
        raise IRError("points must be finite (NaN or inf given)")
    return X


def _down_add(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Largest double <= x + t (real sum), elementwise; t >= 0."""
    with np.errstate(over="ignore", invalid="ignore"):
        s = x + t
        bv = s - x
        err = (x - (s - bv)) + (t - bv)  # TwoSum: s + err == x + t exactly (finite s)
    return np.where(err < 0, np.nextafter(s, -np.inf), np.minimum(s, DBL_MAX))


def _up_sub(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Smallest double >= x - t (real difference), elementwise; t >= 0."""
    return -_down_add(-x, t)


_SPLIT = 134217729.0  # 2**27 + 1: Veltkamp's splitter for Dekker's exact product


def _two_sum(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """s, e with s = fl(a + b) and s + e = a + b exactly (Knuth's TwoSum; finite s)."""
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


def _floor_add_mul(x: np.ndarray, t: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The largest double <= x + t·w (real arithmetic), elementwise, t, w >= 0, clipped to
    ±DBL_MAX.

    t·w = p + f exactly (Dekker), x + p = s + e1, e1 + f = g + e2, s + g = S + e3 (TwoSum),
    so x + t·w = S + e3 + e2 exactly, and fl(e3 + e2) has the sign of e3 + e2. S is the
    sum rounded to nearest of a value within a tiny e2 of x + t·w, so the floor is S, or
    the double below it where e3 + e2 < 0. Where the split could overflow or its products
    underflow (|t·w| below 2**-900), the rationals decide."""
    with np.errstate(over="ignore", invalid="ignore", under="ignore"):
        p = t * w
        th = _SPLIT * t
        th = th - (th - t)
        tl = t - th
        wh = _SPLIT * w
        wh = wh - (wh - w)
        wl = w - wh
        f = (((th * wh - p) + th * wl) + tl * wh) + tl * wl  # t·w − p, exactly
        s, e1 = _two_sum(x, p)
        g, e2 = _two_sum(e1, f)
        S, e3 = _two_sum(s, g)
        out = np.where(e3 + e2 < 0, np.nextafter(S, -np.inf), S)
    x, t, w = np.broadcast_arrays(x, t, w)
    sure = (
        ((p == 0) | (p >= 2.0**-900))
        & (p < 1e290)
        & (t < 1e290)
        & (w < 1e290)
        & (np.abs(x) < 1e290)
        & np.isfinite(S)
    )
    if not sure.all():
        out = np.array(out, dtype=np.float64)
        for i in zip(*np.nonzero(~sure), strict=True):
            if math.isinf(t[i]) or math.isinf(w[i]):  # t, w > 0: x + t·w is +inf
                out[i] = DBL_MAX
                continue
            value = Fraction(float(x[i])) + Fraction(float(t[i])) * Fraction(float(w[i]))
            out[i] = DBL_MAX if value >= Fraction(DBL_MAX) else max(-DBL_MAX, float_down(value))
    return out


@dataclass(frozen=True)
class _Pairs:
    """Some (point, leaf) pairs for one direction (sign of the output), as flat arrays."""

    reg: Regions
    q: Query
    sign: float
    p: np.ndarray  # (K,) point of each pair
    r: np.ndarray  # (K,) leaf row of each pair
    x: np.ndarray  # (K, n)
    lo: np.ndarray  # (K, n)
    hi: np.ndarray  # (K, n)
    c: np.ndarray  # (K, n): maximize c·x
    d: np.ndarray  # (K,) weighted L∞ distance from x to the leaf box (movable inputs)

    @staticmethod
    def of(
        reg: Regions, q: Query, X: np.ndarray, sign: float, p: np.ndarray, r: np.ndarray
    ) -> _Pairs:
        x, lo, hi = X[p], reg.lo[r], reg.hi[r]
        with np.errstate(over="ignore"):  # a gap beyond DBL_MAX is inf: rounded up
            gap = np.where(q.movable, np.maximum(np.maximum(lo - x, x - hi), 0.0), 0.0) / q.width
        return _Pairs(
            reg,
            q,
            sign,
            p,
            r,
            x,
            lo,
            hi,
            sign * reg.coef[r, q.output, :],
            gap.max(axis=1, initial=0.0),
        )

    def __len__(self) -> int:
        return len(self.p)

    def extreme(self) -> np.ndarray:
        """(K, n) each leaf box's vertex extreme for the output; coordinates with no
        influence stay as close to x as the box allows."""
        near = np.clip(self.x, self.lo, self.hi)
        moved = np.where(self.c > 0, self.hi, np.where(self.c < 0, self.lo, near))
        return np.where(self.q.movable, moved, self.x)

    def saturate(self) -> np.ndarray:
        """The radius at which every influential coordinate reached its box end."""
        with np.errstate(over="ignore"):  # beyond DBL_MAX: inf, rounded up
            stop = np.where(self.c > 0, self.hi - self.x, self.x - self.lo) / self.q.width
        return np.maximum(self.d, np.where(np.abs(self.c) > 0, stop, 0.0).max(axis=1, initial=0.0))

    def rounding(self, t: np.ndarray) -> np.ndarray:
        """(K,) a bound on |float64 leaf sum − real leaf sum| at any input within t (times
        the units) of x in the leaf box, as the reference evaluator sums (bias + c0·x0 +
        ..., left to right; k terms: at most k·eps/2 of the terms' magnitudes, here
        (k + 2)·eps), plus half the smallest subnormal per product (which may underflow)."""
        terms = self.reg.terms
        k = max((len(out) for row in terms for out in row), default=0) if terms else self.c.shape[1]
        acoef = np.abs(self.c)
        if any(len({f for f, _ in out}) < len(out) for row in terms for out in row):
            acoef = np.zeros_like(self.c)  # a feature in two terms: |c| can understate
            for i, r in enumerate(self.r.tolist()):
                for f, coef in terms[r][self.q.output]:
                    acoef[i, f] += abs(coef)
        with np.errstate(over="ignore", invalid="ignore"):
            step = t[:, None] * self.q.width
            reach = np.maximum(
                np.abs(np.clip(self.x - step, self.lo, self.hi)),
                np.abs(np.clip(self.x + step, self.lo, self.hi)),
            )
            mag = np.where(self.q.movable, reach, np.abs(self.x))
            total = np.abs(self.reg.bias[self.r, self.q.output]) + (acoef * mag).sum(axis=1)
            return (k + 2) * _EPS * total + (k + 1) * 2.0**-1074

    def crossing(self, threshold: float | np.ndarray) -> np.ndarray:
        """Real-arithmetic smallest t >= d where the leaf's extreme reaches ``threshold``
        (in sign-adjusted leaf-value units, one per pair or one for all); inf where it
        never does."""
        c, lo, hi, x, w, mov = self.c, self.lo, self.hi, self.x, self.q.width, self.q.movable
        with np.errstate(over="ignore", invalid="ignore"):
            t0 = self.d[:, None]  # the radius-d box touches the leaf: start there
            v0 = np.where(c > 0, np.minimum(hi, x + t0 * w), np.maximum(lo, x - t0 * w))
            fixed_part = np.where(mov, 0.0, c * x).sum(axis=1)
            val = (
                self.sign * self.reg.bias[self.r, self.q.output]
                + fixed_part
                + np.where(mov, c * v0, 0.0).sum(axis=1)
            )
            slope_w = np.where(mov, np.abs(c) * w, 0.0)
            stop = np.where(c > 0, hi - x, x - lo) / w  # radius at which each coordinate saturates
            active = (slope_w > 0) & (stop > self.d[:, None])
            stop = np.where(active, stop, np.inf)
            order = np.argsort(stop, axis=1)
            stop = np.take_along_axis(stop, order, axis=1)
            slope_w = np.take_along_axis(np.where(active, slope_w, 0.0), order, axis=1)
            slope = slope_w.sum(axis=1)
            t = self.d.copy()
            tstar = np.where(val >= threshold, self.d, np.inf)
            done = val >= threshold
            for k in range(stop.shape[1]):
                if not (~done & (slope > 0)).any():
                    break  # nothing left that can still cross (constant leaves: at once)
                end = stop[:, k]
                reach = val + slope * (end - t)
                hit = ~done & (slope > 0) & (reach >= threshold)
                tstar = np.where(hit, t + (threshold - val) / np.where(hit, slope, 1.0), tstar)
                done |= hit
                val, t, slope = reach, end, slope - slope_w[:, k]
        return tstar


_Found = tuple[_Pairs, np.ndarray, np.ndarray]  # pairs, their radii and witnesses


def _deployed_outside(policy: Policy, q: Query, V: np.ndarray, leaves: np.ndarray) -> np.ndarray:
    """Whether the deployed output at each vertex (in the given leaf) leaves the range."""
    return outside(q, evaluate_in_leaves(policy, V, leaves)[:, q.output])


def _leaf_feasible(policy: Policy, reg: Regions, q: Query, sign: float) -> np.ndarray:
    """(L,) whether each leaf's extreme vertex, all inputs moving, leaves the range (the
    sign of a zero term at the vertex can differ from the per-point vertex, never whether
    the output is outside). Cached per region and question."""

    def build() -> np.ndarray:
        V, _ = vertices(reg, q.output, sign > 0)
        return _deployed_outside(policy, q, V, reg.leaf) if len(reg) else np.zeros(0, bool)

    return per_region(policy, "verify.leaf_feasible", reg, _side_key(q, sign), build, 64)


def _feasible_either(policy: Policy, reg: Regions, q: Query) -> np.ndarray:
    """(L,) ``_leaf_feasible`` by either end of the range (a leaf with a coefficient may
    leave it at one side's vertex only)."""
    feasible = np.zeros(len(reg), dtype=bool)
    for sign, threshold in ((1.0, q.above), (-1.0, q.below)):
        if threshold is not None:
            feasible |= _leaf_feasible(policy, reg, q, sign)
    return feasible


def _side_key(q: Query, sign: float) -> tuple[object, ...]:
    """What the feasible leaves of one side of a question depend on."""
    return (q.output, q.above, q.below, q.low, q.high, sign)  # 0.0: both sides


def _indexed(points: int, rows: int) -> bool:
    """Whether the tree's boxes find the near leaves faster than the matrix (measured)."""
    return rows >= _INDEX_ROWS and points * rows >= _INDEX_PAIRS


def _side(
    policy: Policy, reg: Regions, q: Query, X: np.ndarray, sign: float, threshold: float
) -> _Found | None:
    """Every pair that can decide each point's answer on one side, bisected: (pairs,
    radius, witness).

    First the pairs the all-pairs closed form would pick (t* within ``_TIE`` of the
    point's best), found without the closed form for far leaves, whose distance d <= t*
    already exceeds a crossing found nearer. Their float radii R are exact, but t* is
    real arithmetic: where the float64 leaf sum rounds (cancellation, underflow) a leaf's
    float crossing can lie far from its t*, so R can exceed the best t* and another leaf
    can cross in floats before R. So then every pair with d <= R whose float crossing is
    not surely beyond R — the real crossing of the threshold lowered by the sum's largest
    rounding at radius R (``_Pairs.rounding``) — is bisected too; what is left cannot be
    nearer than R."""
    every = q.movable.all()
    rows = np.flatnonzero(_leaf_feasible(policy, reg, q, sign)) if every else np.arange(len(reg))
    if not len(rows):
        return None
    near_ = _near(policy, reg, q, X, rows, _side_key(q, sign))
    if not every:  # fixed inputs: whether the vertex leaves depends on the point
        assert isinstance(near_, Dense)
        d = near_.d
        p, k = np.nonzero(np.isfinite(d))
        for part in _chunks(len(p), X.shape[1]):
            pairs = _Pairs.of(reg, q, X, sign, p[part], rows[k[part]])
            bad = _deployed_outside(policy, q, pairs.extreme(), reg.leaf[pairs.r])
            d[p[part][~bad], k[part][~bad]] = np.inf
    near, has = near_.nearest()  # first nearest feasible leaf of each point
    if not has.any():
        return None
    bound = np.full(len(X), -np.inf)  # no point's best t* is above this
    bound[has] = _tstar(reg, q, X, sign, threshold, np.flatnonzero(has), rows[near[has]])[0]
    with np.errstate(over="ignore"):  # as the candidates' test below, at its loosest
        limit = bound * (1 + _TIE) + 1e-300
    # finite d only: a point's bound is inf where its nearest leaf cannot cross this
    # side's threshold (its extreme is outside on the other side), and inf <= inf would
    # take in every leaf that cannot be reached at all
    p, k = near_.within(limit)
    r = rows[k]
    tstar, saturate = _tstar(reg, q, X, sign, threshold, p, r)
    low = np.full(len(X), np.inf)
    np.minimum.at(low, p, tstar)
    with np.errstate(over="ignore"):
        keep = np.flatnonzero(tstar <= low[p] * (1 + _TIE) + 1e-300)
    pairs = _Pairs.of(reg, q, X, sign, p[keep], r[keep])
    radius, witness = _bisect(policy, q, pairs, tstar[keep], saturate[keep])
    best = np.full(len(X), np.inf)
    np.minimum.at(best, pairs.p, radius)
    # d is two roundings from the exact distance, which no witness of the leaf undercuts
    with np.errstate(over="ignore"):
        p2, k2 = near_.within(best * (1 + 4 * _EPS))
    tried = p[keep] * len(rows) + k[keep]  # ascending, as within gives the pairs
    codes = p2 * len(rows) + k2
    if len(tried):
        untried = tried[np.minimum(np.searchsorted(tried, codes), len(tried) - 1)] != codes
        p2, k2 = p2[untried], k2[untried]
    if not len(p2):
        return pairs, radius, witness
    more = np.zeros(len(p2), dtype=bool)
    for part in _chunks(len(p2), X.shape[1]):
        cand = _Pairs.of(reg, q, X, sign, p2[part], rows[k2[part]])
        r_cap = best[cand.p]
        lowered = sign * threshold - 2 * cand.rounding(r_cap)  # 2x: the closed form's own
        with np.errstate(over="ignore"):
            more[part] = cand.crossing(lowered) * (1 - 2.0**-40) <= r_cap
    if not more.any():
        return pairs, radius, witness
    p2, r2 = p2[more], rows[k2[more]]
    tstar2, saturate2 = _tstar(reg, q, X, sign, threshold, p2, r2)
    extra = _Pairs.of(reg, q, X, sign, p2, r2)
    radius2, witness2 = _bisect(policy, q, extra, tstar2, saturate2)
    both = _Pairs.of(reg, q, X, sign, np.concatenate([pairs.p, p2]), np.concatenate([pairs.r, r2]))
    return both, np.concatenate([radius, radius2]), np.concatenate([witness, witness2])


def _nearest_boxes(
    reg: Regions,
    q: Query,
    X: np.ndarray,
    near_: Near,
    rows: np.ndarray,
    near: np.ndarray,
    has: np.ndarray,
) -> _Found:
    """The pairs, radii and witnesses of ``_side`` for ``rows`` whose output is constant
    (``_constant_sides``): a leaf's witness at every radius is its box's point nearest x,
    so each pair's radius is that point's distance, rounded up (what ``_bisect`` finds,
    without the search). A pair's rounded distance d is at most its radius, and the radius
    at most the double above d (rounding is monotone), so every pair with d at most the
    double above the nearest's is measured: no other pair can be as near."""
    idx = np.flatnonzero(has)
    cap = np.full(len(X), -np.inf)
    with np.errstate(over="ignore"):  # above DBL_MAX: inf, which no finite d exceeds
        cap[idx] = np.nextafter(_Pairs.of(reg, q, X, 1.0, idx, rows[near[idx]]).d, np.inf)
    p, k = near_.within(cap)
    pairs = _Pairs.of(reg, q, X, 1.0, p, rows[k])
    witness = np.clip(pairs.x, pairs.lo, pairs.hi)
    return pairs, _linf_distance(witness, pairs.x), witness


def _near(
    policy: Policy, reg: Regions, q: Query, X: np.ndarray, rows: np.ndarray, key: tuple[object, ...]
) -> Near:
    """The distances from the points to the leaf boxes of ``rows`` (which ``key``
    determines): the matrix where it costs less, and where it fits in a chunk's memory;
    else the tree's boxes (every input moving)."""
    if q.movable.all() and (_indexed(len(X), len(rows)) or len(X) * len(rows) > _CHUNK_ELEMENTS):
        return Indexed(hierarchy(policy, reg, key, rows), reg, q, X, rows)
    return Dense(reg, q, X, rows)


def _constant_sides(policy: Policy, reg: Regions, q: Query, X: np.ndarray) -> list[_Found] | None:
    """Both sides at once where the output is constant in every leaf that leaves the range
    (no coefficient on it), every input moves and is measured in its own unit: the nearest
    such leaf box is the answer, whichever side it leaves by, so one search over all of
    them (``_nearest_boxes``); None where that does not hold."""
    if not (q.movable.all() and q.scale == "units"):
        return None
    rows = np.flatnonzero(_feasible_either(policy, reg, q))
    if reg.coef[rows, q.output, :].any():
        return None
    if not len(rows):
        return []
    near_ = _near(policy, reg, q, X, rows, _side_key(q, 0.0))
    near, has = near_.nearest()
    return [_nearest_boxes(reg, q, X, near_, rows, near, has)] if has.any() else []


def _beyond_doubles(
    policy: Policy, reg: Regions, q: Query, X: np.ndarray, none: np.ndarray, far: np.ndarray
) -> int | None:
    """The first point whose nearest input leaving the range is farther than every
    double, so that no radius (and no "none") is right: one with a leaf found at radius
    inf (``far``), or one left without a leaf (``none``) that some leaf able to leave the
    range (at a vertex, every input moving) holds on its fixed inputs but lies farther
    from, on the moving ones, than every double (the gap, or its ratio to the unit,
    overflows, so the search saw no finite distance). Cheap where no gap can overflow."""
    candidates = [int(p) for p in np.flatnonzero(far)]
    points = np.flatnonzero(none)
    if not len(points):
        return min(candidates, default=None)
    feasible = _feasible_either(policy, reg, q)
    if not feasible.any():
        return min(candidates, default=None)
    lo, hi = reg.lo[feasible], reg.hi[feasible]
    mov = q.movable
    ends = np.abs(np.concatenate([lo[:, mov], hi[:, mov]]).reshape(-1))
    with np.errstate(over="ignore"):
        largest = np.abs(X[points][:, mov]).max(initial=0.0) + ends[np.isfinite(ends)].max(
            initial=0.0
        )
        if largest / q.width[mov].min(initial=np.inf) < DBL_MAX / 4:
            return min(candidates, default=None)  # every gap is below DBL_MAX, with room
    for p in points:
        x = X[p]
        with np.errstate(over="ignore", invalid="ignore"):
            gap = np.maximum(lo - x, x - hi) / q.width
        holds = ((lo <= x) & (x <= hi))[:, ~mov].all(axis=1)
        if (holds & (gap[:, mov] == np.inf).any(axis=1)).any():
            candidates.append(int(p))
            break
    return min(candidates, default=None)


def _chunks(count: int, n: int) -> list[slice]:
    step = max(1, _CHUNK_ELEMENTS // max(1, n))
    return [slice(s, min(count, s + step)) for s in range(0, count, step)]


def _tstar(
    reg: Regions,
    q: Query,
    X: np.ndarray,
    sign: float,
    threshold: float,
    p: np.ndarray,
    r: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Each pair's t* (the saturation radius where real arithmetic misses a crossing the
    floats make), and its saturation radius; in chunks that bound memory."""
    tstar, saturate = np.empty(len(p)), np.empty(len(p))
    for part in _chunks(len(p), X.shape[1]):
        pairs = _Pairs.of(reg, q, X, sign, p[part], r[part])
        t, s = pairs.crossing(sign * threshold), pairs.saturate()
        tstar[part], saturate[part] = np.where(np.isfinite(t), t, s), s
    return tstar, saturate


def _linf_chunk(
    policy: Policy, reg: Regions, q: Query, X: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per point: the L∞ radius, its witness and its leaf id (-1: none; a leaf with radius
    inf: the nearest input leaving the range is farther than every double)."""
    P = X.shape[0]
    best_t = np.full(P, np.inf)
    best_x = np.zeros_like(X)
    best_leaf = np.full(P, -1, dtype=np.intp)
    sides = _constant_sides(policy, reg, q, X)
    if sides is None:
        found = (
            _side(policy, reg, q, X, sign, threshold)
            for sign, threshold in ((1.0, q.above), (-1.0, q.below))
            if threshold is not None
        )
        sides = [f for f in found if f is not None]
    for pairs, radius, witness in sides:
        leaf = reg.leaf[pairs.r]
        # per point: smallest radius, then lowest leaf id, against what the other side found
        radius = np.concatenate([best_t, radius])
        leaf = np.concatenate([np.where(best_leaf < 0, np.iinfo(np.intp).max, best_leaf), leaf])
        owner = np.concatenate([np.arange(P), pairs.p])
        witness = np.concatenate([best_x, witness])
        order = np.lexsort((leaf, radius, owner))
        first = order[np.r_[True, owner[order][1:] != owner[order][:-1]]]
        best_t = radius[first]
        best_x = witness[first]
        best_leaf = np.where(leaf[first] == np.iinfo(np.intp).max, -1, leaf[first])
    return best_t, best_x, best_leaf


def _bisect(
    policy: Policy, q: Query, pairs: _Pairs, tstar: np.ndarray, saturate: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """For each (point, leaf) pair: the smallest double t whose vertex the deployed output
    really puts outside [a, b] (searched around the real t*), its vertex and exact radius."""
    x, lo, hi, c = pairs.x, pairs.lo, pairs.hi, pairs.c
    mov = np.broadcast_to(q.movable, x.shape)
    leaf = pairs.reg.leaf[pairs.r]
    transform = policy.outputs[q.output].transform
    weighted = q.scale != "units"

    def vertex(t: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Vertices at radius t for the pairs ``k``: each coordinate the double nearest its
        extreme that is still within t (times its unit) of x."""
        t = t[:, None]
        xk, lok, hik, ck = x[k], lo[k], hi[k], c[k]
        # clipped to the box both ways: d is rounded, and x + d may fall short of lo
        if weighted:  # the last double within t·w, exactly (not t·w rounded, then added)
            up = np.clip(_floor_add_mul(xk, t, q.width), lok, hik)
            down = np.clip(-_floor_add_mul(-xk, t, q.width), lok, hik)
        else:
            up = np.clip(_down_add(xk, t), lok, hik)
            down = np.clip(_up_sub(xk, t), lok, hik)
        moved = np.where(ck > 0, up, np.where(ck < 0, down, np.clip(xk, lok, hik)))
        return np.where(mov[k], moved, xk)

    def bad(t: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Whether the vertex at t leaves [a, b]; it lies in the pair's leaf by construction."""
        u = evaluate_in_leaves(policy, vertex(t, k), leaf[k], raw=True)[:, q.output]
        return outside(q, apply_transform(transform, u))

    K = len(pairs)
    everyone = np.arange(K)
    # weighted d is rounded twice ((lo − x) / w) and may exceed the exact distance by an
    # ulp; two doubles below it is surely not above (the vertices are clipped to the box)
    d = np.nextafter(np.nextafter(pairs.d, 0.0), 0.0) if weighted else pairs.d
    # A tight bracket around the real crossing t*; where rounding puts the float crossing
    # outside it, fall back to [d, inf] (inf: every coordinate saturated, known bad).
    lo_t = np.maximum(d, tstar * (1 - _BRACKET))
    # tstar·(1 + _BRACKET) overflows to inf only for tstar within 2**-46 of DBL_MAX; the
    # real product then exceeds every double, so min(inf, saturate) is saturate, as it
    # would be unrounded (and inf where saturate is inf: the end known to be bad)
    with np.errstate(over="ignore"):
        hi_t = np.maximum(lo_t, np.minimum(tstar * (1 + _BRACKET), saturate))
    first = bad(np.concatenate([hi_t, lo_t, d]), np.tile(everyone, 3)).reshape(3, K)
    hi_t = np.where(first[0], hi_t, np.inf)
    lo_t = np.where(first[1], d, lo_t)
    at_d = first[1] & first[2]
    hi_t = np.where(at_d, d, hi_t)
    # Search the doubles themselves: t >= 0, so their bits order like int64. Each round
    # probes _GRID points of every open bracket in one batch and keeps the sub-bracket
    # where the outcome flips (it is monotone in t).
    lo_k, hi_k = lo_t.view(np.int64).copy(), hi_t.view(np.int64).copy()
    open_ = np.flatnonzero(~at_d & (hi_k - lo_k > 1))
    grid = int(np.clip(_GRID_ROWS // max(1, K), 2, _GRID))  # few pairs: wide rounds
    steps = np.arange(1, grid, dtype=np.int64)
    while open_.size:  # invariant: bad(hi), not bad(lo)
        width = (hi_k[open_] - lo_k[open_])[:, None]
        stride = np.where(width >= grid, width // grid, 1)  # no int64 overflow
        probe = np.clip(
            lo_k[open_, None] + stride * steps, lo_k[open_, None] + 1, hi_k[open_, None] - 1
        )  # (K, G-1), ascending
        owners = np.repeat(open_, len(steps))
        is_bad = bad(probe.reshape(-1).view(np.float64), owners).reshape(probe.shape)
        first_bad = np.where(is_bad.any(axis=1), is_bad.argmax(axis=1), len(steps))
        rows = np.arange(len(open_))
        new_hi = np.where(
            first_bad < len(steps), probe[rows, np.minimum(first_bad, len(steps) - 1)], hi_k[open_]
        )
        new_lo = np.where(first_bad > 0, probe[rows, np.maximum(first_bad - 1, 0)], lo_k[open_])
        hi_k[open_], lo_k[open_] = new_hi, new_lo
        open_ = open_[hi_k[open_] - lo_k[open_] > 1]
    witness = vertex(hi_k.view(np.float64), everyone)
    radius = _weighted_linf(witness, x, q.width) if weighted else _linf_distance(witness, x)
    return radius, witness


def _two_diff(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """s, e with s = fl(a − b) and s + e = a − b exactly (TwoSum)."""
    s = a - b
    bb = s - a
    return s, (a - (s - bb)) + (-b - bb)


def _linf_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """max |a − b| per row, rounded up so it never understates the real distance."""
    with np.errstate(over="ignore", invalid="ignore"):
        s, e = _two_diff(a, b)
    mag = np.abs(s)
    under = ((s >= 0) & (e > 0)) | ((s < 0) & (e < 0))
    return np.where(under, np.nextafter(mag, np.inf), mag).max(axis=1, initial=0.0)


def _weighted_linf(a: np.ndarray, b: np.ndarray, width: np.ndarray) -> np.ndarray:
    """max |a − b| / width per row, exactly (rational arithmetic on the coordinates whose
    float estimate can be the largest), rounded up to a double."""
    with np.errstate(over="ignore", invalid="ignore"):
        est = np.abs(a - b) / width
    top = est.max(axis=1, initial=0.0)
    out = np.empty(len(a))
    for i in range(len(a)):
        ks = np.flatnonzero(est[i] >= top[i] * (1 - 1e-12))
        out[i] = float_up(
            max(
                (
                    abs(Fraction(float(a[i, k])) - Fraction(float(b[i, k])))
                    / Fraction(float(width[k]))
                    for k in ks
                ),
                default=Fraction(0),
            )
        )
    return out


def min_perturbation(
    policy: Policy,
    x: Any,
    output: str | int,
    allowed: tuple[float | None, float | None],
    *,
    norm: Norm = "inf",
    features: Sequence[str] | None = None,
    domain: Box | Bounds | None = None,
    scale: Scale = "units",
) -> Perturbation:
    """The smallest change of ``x`` (in ``norm``) that drives the deployed ``output`` out of
    ``allowed`` = (a, b) (None = unbounded side) while staying in the domain.

    ``features`` limits which inputs may move (the others stay at x); ``domain`` narrows the
    declared domain. ``scale``: ``"units"`` measures each input in its own unit;
    ``"domain"`` as a fraction of its declared domain's width (IRError when an input that
    may move has no finite domain); a mapping name -> unit sets the units by hand. Radius 0
    means x itself is already outside the range.
    """
    return min_perturbation_batch(
        policy,
        np.asarray(x, dtype=np.float64).reshape(1, -1),
        output,
        allowed,
        norm=norm,
        features=features,
        domain=domain,
        scale=scale,
    )[0]


def _replay(policy: Policy, W: np.ndarray, output: int) -> tuple[np.ndarray, np.ndarray]:
    """The leaf each witness reaches and its deployed output there, by the reference
    evaluator: for a few witnesses its list path, which routes each one once."""
    if len(W) <= _REPLAY_ROWS:
        leaves, values = evaluate_row_outputs(policy, W.tolist(), [output] * len(W))
        return np.array(leaves, dtype=np.intp), np.array(values)
    return leaf_index(policy, W), evaluate(policy, W)[:, output]


def _all_set(results: list[Perturbation | None]) -> list[Perturbation]:
    """``results`` once every row has its answer (the caller sets each one)."""
    done = [r for r in results if r is not None]
    assert len(done) == len(results)
    return done


def min_perturbation_batch(
    policy: Policy,
    X: Any,
    output: str | int,
    allowed: tuple[float | None, float | None],
    *,
    norm: Norm = "inf",
    features: Sequence[str] | None = None,
    domain: Box | Bounds | None = None,
    scale: Scale = "units",
) -> list[Perturbation]:
    """``min_perturbation`` for every row of ``X``, the same answers as one call per point.
    For L∞ the points are answered together: by one (points × leaves) distance matrix, or,
    from ``_INDEX_ROWS`` leaves and ``_INDEX_PAIRS`` (point, leaf) pairs, by a descent of
    the tree's own bounding boxes (``verify.nearest``), which visits only the leaves near
    each point."""
    if norm not in NORMS:
        raise IRError(f"unknown norm {norm!r}; use one of: {', '.join(NORMS)}")
    q = _query(policy, output, allowed, features, scale)
    X = _points(policy, X)
    region = domain_box(policy, domain)
    reg = regions(policy, domain)
    method = method_text(norm)
    nan = None if nan_free(policy)[q.output] else nan_witness(reg, q.output)
    if nan is not None:  # no radius would be right without the distance to the NaN set
        r, x = nan
        raise IRError(
            f"output {policy.outputs[q.output].name!r} is NaN (float overflow, "
            f"inf - inf) in leaf {int(reg.leaf[r])} at {tuple(x.tolist())!r}: "
            "bound the domain to analyse robustness"
        )
    results: list[Perturbation | None] = [None] * X.shape[0]
    if len(reg) == 0:
        return [Perturbation(None, None, None, None, norm, method, q.scale)] * X.shape[0]
    # Points already outside the range (inside the region): radius 0, witness the point.
    leaf0 = leaf_index(policy, X)
    y0 = evaluate_in_leaves(policy, X, leaf0)[:, q.output]  # as evaluate, routed once
    zero = region.contains(X) & outside(q, y0)
    for p in np.flatnonzero(zero):
        results[p] = Perturbation(
            0.0, tuple(X[p].tolist()), int(leaf0[p]), float(y0[p]), norm, method, q.scale
        )
    rest = np.flatnonzero(~zero)
    if norm != "inf":
        from .convex import min_perturbation_convex

        for p in rest:
            results[p] = min_perturbation_convex(policy, reg, q, X[p], norm)
        return _all_set(results)
    # the matrix holds points × leaves distances, the tree's boxes far fewer (with fixed
    # inputs every search is the matrix)
    indexed = bool(q.movable.all()) and _indexed(len(rest), len(reg))
    per_chunk = _INDEX_CHUNK if indexed else max(1, _CHUNK_ELEMENTS // max(1, len(reg)))
    for start in range(0, len(rest), per_chunk):
        rows = rest[start : start + per_chunk]
        radius, witness, leaf = _linf_chunk(policy, reg, q, X[rows])
        far = _beyond_doubles(policy, reg, q, X[rows], leaf < 0, (leaf >= 0) & (radius == np.inf))
        if far is not None:
            raise IRError(
                f"point {int(rows[far])}: the inputs nearest to it that leave the range lie "
                "farther than the largest double: bound the domain to analyse robustness"
            )
        hit = leaf >= 0
        values = np.full(len(rows), np.nan)
        if hit.any():
            reached, values[hit] = _replay(policy, witness[hit], q.output)
            if not (np.array_equal(reached, leaf[hit]) and outside(q, values[hit]).all()):
                raise RuntimeError("a perturbation witness failed its replay (please report)")
        for k, p in enumerate(rows):
            results[p] = (
                Perturbation(
                    float(radius[k]),
                    tuple(witness[k].tolist()),
                    int(leaf[k]),
                    float(values[k]),
                    norm,
                    method,
                    q.scale,
                )
                if hit[k]
                else Perturbation(None, None, None, None, norm, method, q.scale)
            )
    return _all_set(results)
