"""Minimal adversarial perturbations (chapter 7.5, eq. 7.9-7.11, generalized to linear leaves).

Question: the smallest ‖λ‖ such that x + λ lies in the domain and the deployed output
leaves the allowed interval [a, b]; optionally only some features may move.

Per leaf (its float box [lo, hi]) and per direction (above b, below a):

- L∞, closed form. At radius t the reachable part of the leaf is the box
  [max(lo, x − t), min(hi, x + t)], non-empty from t = d (the L∞ distance from x to the
  leaf box). The output's extreme over it is at the vertex its coefficient signs pick, and
  as a function of t that extreme is concave, piecewise linear and non-decreasing, with a
  breakpoint where each coordinate hits its box end. Walking the breakpoints gives the
  exact real-arithmetic crossing t* — no solver. The deployed output at the vertex is then
  checked with the reference evaluator and t is bisected over the doubles around t*, so the
  witness is a float64 input the controller really maps outside [a, b], and the radius
  reported is that witness's distance (float-exact; within rounding of t*).
- L1 and L2: per leaf, a convex program (LP / SOCP) with cvxpy: min ‖x − x0‖ over the leaf
  box with the output's leaf function past the bound. Leaves are visited in order of
  their L∞ distance (a lower bound on both norms) and skipped once it exceeds the best
  radius found. Results are accurate to the solver tolerance; witnesses are replayed.

Whether a leaf can leave [a, b] at all is decided in float64 exactly: the deployed output
at the leaf's extreme vertex (see ``verify.ranges``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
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
    leaf_index,
)
from icct.ir.boxes import Bounds

from .floats import DBL_MAX, first_above, last_below
from .ranges import nan_witness
from .regions import Regions, regions

Norm = Literal["inf", "1", "2"]
NORMS: tuple[str, ...] = ("inf", "1", "2")
_CHUNK_ELEMENTS = 1 << 21  # points × leaves × inputs per vectorized chunk
_BRACKET = 2.0 ** -46  # relative width around t* searched over the doubles
_GRID = 256  # most probes per bracket and round of that search
_GRID_ROWS = 1 << 14  # probes per round over all brackets


@dataclass(frozen=True)
class Perturbation:
    """The smallest perturbation found, or radius None: nothing in the domain (with only the
    allowed features moving) leaves the allowed range."""

    radius: float | None
    witness: tuple[float, ...] | None
    leaf: int | None
    value: float | None  # the deployed output at the witness
    norm: str
    method: str


@dataclass(frozen=True)
class _Query:
    """A validated min_perturbation question."""

    output: int
    above: float | None  # smallest leaf value whose deployed output exceeds b
    below: float | None  # largest leaf value whose deployed output is below a
    low: float | None
    high: float | None
    movable: np.ndarray  # (n,) bool


def _query(policy: Policy, output: str | int, allowed: tuple[float | None, float | None],
           features: Sequence[str] | None) -> _Query:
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
    return _Query(j, None if b is None else first_above(transform, b),
                  None if a is None else last_below(transform, a), a, b, movable)


def _points(policy: Policy, X: Any) -> np.ndarray:
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != len(policy.inputs):
        raise IRError(f"expected points with {len(policy.inputs)} inputs, got shape {X.shape}")
    if not np.isfinite(X).all():
        raise IRError("points must be finite (NaN or inf given)")
    return X


def _outside(q: _Query, y: np.ndarray) -> np.ndarray:
    """Deployed outputs outside [a, b] (NaN counts as outside: it is in no interval)."""
    out = np.isnan(y)
    if q.high is not None:
        out |= y > q.high
    if q.low is not None:
        out |= y < q.low
    return out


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


class _Leaves:
    """One chunk of points against every leaf, for one direction (sign of the output)."""

    def __init__(self, reg: Regions, q: _Query, X: np.ndarray, sign: float) -> None:
        self.reg, self.q, self.X, self.sign = reg, q, X, sign
        lo, hi = reg.lo[None], reg.hi[None]  # (1, L, n)
        x = X[:, None, :]  # (P, 1, n)
        c = sign * reg.coef[None, :, q.output, :]  # (1, L, n): maximize c·x
        mov = q.movable[None, None, :]
        fixed_ok = (mov | ((lo <= x) & (x <= hi))).all(axis=2)  # (P, L)
        gap = np.where(mov, np.maximum(np.maximum(lo - x, x - hi), 0.0), 0.0)
        self.d = gap.max(axis=2)  # L∞ distance to each leaf box (P, L)
        self.reachable = fixed_ok
        self.c, self.lo, self.hi, self.x, self.mov = c, lo, hi, x, mov

    def extreme(self) -> np.ndarray:
        """(P, L, n) each leaf box's vertex extreme for the output; coordinates with no
        influence stay as close to x as the box allows."""
        near = np.clip(self.x, self.lo, self.hi)
        moved = np.where(self.c > 0, self.hi, np.where(self.c < 0, self.lo, near))
        return np.where(self.mov, moved, self.x)

    def crossing(self, threshold: float) -> np.ndarray:
        """Real-arithmetic smallest t >= d where the leaf's extreme reaches ``threshold``
        (in sign-adjusted leaf-value units); inf where it never does."""
        c, lo, hi, x = self.c, self.lo, self.hi, self.x
        with np.errstate(over="ignore", invalid="ignore"):
            t0 = self.d[..., None]  # the radius-d box touches the leaf: start there
            v0 = np.where(c > 0, np.minimum(hi, x + t0), np.maximum(lo, x - t0))
            fixed_part = np.where(self.mov, 0.0, c * x).sum(axis=2)
            val = (self.sign * self.reg.bias[None, :, self.q.output] + fixed_part
                   + np.where(self.mov, c * v0, 0.0).sum(axis=2))
            w = np.where(self.mov, np.abs(c), 0.0)
            stop = np.where(c > 0, hi - x, x - lo)  # radius at which each coordinate saturates
            active = (w > 0) & (stop > self.d[..., None])
            stop = np.where(active, stop, np.inf)
            order = np.argsort(stop, axis=2)
            stop = np.take_along_axis(stop, order, axis=2)
            w = np.take_along_axis(np.where(active, w, 0.0), order, axis=2)
            slope = w.sum(axis=2)
            t = self.d.copy()
            tstar = np.where(val >= threshold, self.d, np.inf)
            done = val >= threshold
            for k in range(stop.shape[2]):
                end = stop[..., k]
                reach = val + slope * (end - t)
                hit = ~done & (slope > 0) & (reach >= threshold)
                tstar = np.where(hit, t + (threshold - val) / np.where(hit, slope, 1.0), tstar)
                done |= hit
                val, t, slope = reach, end, slope - w[..., k]
        return tstar


def _deployed_outside(policy: Policy, q: _Query, V: np.ndarray) -> np.ndarray:
    flat = V.reshape(-1, V.shape[-1])
    return _outside(q, evaluate(policy, flat)[:, q.output]).reshape(V.shape[:-1])


def _linf_chunk(policy: Policy, reg: Regions, q: _Query,
                X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per point: the L∞ radius (inf: none), its witness and its leaf id (-1: none)."""
    P = X.shape[0]
    best_t = np.full(P, np.inf)
    best_x = np.zeros_like(X)
    best_leaf = np.full(P, -1, dtype=np.intp)
    for sign, threshold in ((1.0, q.above), (-1.0, q.below)):
        if threshold is None:
            continue
        side = _Leaves(reg, q, X, sign)
        feasible = side.reachable & _deployed_outside(policy, q, side.extreme())
        if not feasible.any():
            continue
        tstar = side.crossing(sign * threshold)
        saturate = np.maximum(side.d, np.where(
            np.abs(side.c) > 0, np.where(side.c > 0, side.hi - side.x, side.x - side.lo),
            0.0).max(axis=2))
        tstar = np.where(np.isfinite(tstar), tstar, saturate)  # rounding: real misses, float hits
        tstar = np.where(feasible, tstar, np.inf)
        low_t = tstar.min(axis=1, initial=np.inf)
        candidates = feasible & (tstar <= low_t[:, None] * (1 + 1e-9) + 1e-300)
        p_idx, r_idx = np.nonzero(candidates)
        radius, witness = _bisect(policy, q, side, p_idx, r_idx, tstar[p_idx, r_idx],
                                  saturate[p_idx, r_idx])
        leaf = reg.leaf[r_idx]
        # per point: smallest radius, then lowest leaf id, against what the other side found
        radius = np.concatenate([best_t, radius])
        leaf = np.concatenate([np.where(best_leaf < 0, np.iinfo(np.intp).max, best_leaf), leaf])
        owner = np.concatenate([np.arange(P), p_idx])
        witness = np.concatenate([best_x, witness])
        order = np.lexsort((leaf, radius, owner))
        first = order[np.r_[True, owner[order][1:] != owner[order][:-1]]]
        found = np.isfinite(radius[first])
        best_t = radius[first]
        best_x = witness[first]
        best_leaf = np.where(found, leaf[first], -1)
    return best_t, best_x, best_leaf


def _bisect(policy: Policy, q: _Query, side: _Leaves, p_idx: np.ndarray, r_idx: np.ndarray,
            tstar: np.ndarray, saturate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each (point, leaf) pair: the smallest double t whose vertex the deployed output
    really puts outside [a, b] (searched around the real t*), its vertex and exact radius."""
    x = side.x[p_idx, 0]  # (K, n)
    lo, hi = side.lo[0, r_idx], side.hi[0, r_idx]
    c = side.c[0, r_idx]
    mov = np.broadcast_to(side.mov[0, 0], x.shape)
    leaf = side.reg.leaf[r_idx]
    transform = policy.outputs[q.output].transform

    def vertex(t: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Vertices at radius t for the pairs ``k``: each coordinate the double nearest its
        extreme that is still within t of x."""
        t = t[:, None]
        xk, lok, hik, ck = x[k], lo[k], hi[k], c[k]
        # clipped to the box both ways: d is rounded, and x + d may fall short of lo
        up = np.clip(_down_add(xk, t), lok, hik)
        down = np.clip(_up_sub(xk, t), lok, hik)
        moved = np.where(ck > 0, up, np.where(ck < 0, down, np.clip(xk, lok, hik)))
        return np.where(mov[k], moved, xk)

    def bad(t: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Whether the vertex at t leaves [a, b]; it lies in the pair's leaf by construction."""
        u = evaluate_in_leaves(policy, vertex(t, k), leaf[k], raw=True)[:, q.output]
        return _outside(q, apply_transform(transform, u))

    K = len(p_idx)
    everyone = np.arange(K)
    d = side.d[p_idx, r_idx]
    # A tight bracket around the real crossing t*; where rounding puts the float crossing
    # outside it, fall back to [d, inf] (inf: every coordinate saturated, known bad).
    lo_t = np.maximum(d, tstar * (1 - _BRACKET))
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
        probe = np.clip(lo_k[open_, None] + stride * steps, lo_k[open_, None] + 1,
                        hi_k[open_, None] - 1)  # (K, G-1), ascending
        owners = np.repeat(open_, len(steps))
        is_bad = bad(probe.reshape(-1).view(np.float64), owners).reshape(probe.shape)
        first_bad = np.where(is_bad.any(axis=1), is_bad.argmax(axis=1), len(steps))
        rows = np.arange(len(open_))
        new_hi = np.where(first_bad < len(steps),
                          probe[rows, np.minimum(first_bad, len(steps) - 1)], hi_k[open_])
        new_lo = np.where(first_bad > 0, probe[rows, np.maximum(first_bad - 1, 0)],
                          lo_k[open_])
        hi_k[open_], lo_k[open_] = new_hi, new_lo
        open_ = open_[hi_k[open_] - lo_k[open_] > 1]
    witness = vertex(hi_k.view(np.float64), everyone)
    return _linf_distance(witness, x), witness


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


def min_perturbation(policy: Policy, x: Any, output: str | int,
                     allowed: tuple[float | None, float | None], *, norm: Norm = "inf",
                     features: Sequence[str] | None = None,
                     domain: Box | Bounds | None = None) -> Perturbation:
    """The smallest change of ``x`` (in ``norm``) that drives the deployed ``output`` out of
    ``allowed`` = (a, b) (None = unbounded side) while staying in the domain.

    ``features`` limits which inputs may move (the others stay at x); ``domain`` narrows the
    declared domain. Radius 0 means x itself is already outside the range.
    """
    return min_perturbation_batch(policy, np.asarray(x, dtype=np.float64).reshape(1, -1),
                                  output, allowed, norm=norm, features=features,
                                  domain=domain)[0]


def min_perturbation_batch(policy: Policy, X: Any, output: str | int,
                           allowed: tuple[float | None, float | None], *, norm: Norm = "inf",
                           features: Sequence[str] | None = None,
                           domain: Box | Bounds | None = None) -> list[Perturbation]:
    """``min_perturbation`` for every row of ``X`` (vectorized for L∞)."""
    if norm not in NORMS:
        raise IRError(f"unknown norm {norm!r}; use one of: {', '.join(NORMS)}")
    q = _query(policy, output, allowed, features)
    X = _points(policy, X)
    region = domain_box(policy, domain)
    reg = regions(policy, region)
    nan = nan_witness(reg, q.output)
    if nan is not None:  # no radius would be right without the distance to the NaN set
        r, x = nan
        raise IRError(f"output {policy.outputs[q.output].name!r} is NaN (float overflow, "
                      f"inf - inf) in leaf {int(reg.leaf[r])} at {tuple(x.tolist())!r}: "
                      "bound the domain to analyse robustness")
    results: list[Perturbation | None] = [None] * X.shape[0]
    if len(reg) == 0:
        return [Perturbation(None, None, None, None, norm, _method(norm))] * X.shape[0]
    # Points already outside the range (inside the region): radius 0, witness the point.
    y0 = evaluate(policy, X)[:, q.output]
    zero = region.contains(X) & _outside(q, y0)
    leaf0 = leaf_index(policy, X)
    for p in np.flatnonzero(zero):
        results[p] = Perturbation(0.0, tuple(X[p].tolist()), int(leaf0[p]), float(y0[p]),
                                  norm, _method(norm))
    rest = np.flatnonzero(~zero)
    if norm != "inf":
        from .convex import min_perturbation_convex

        for p in rest:
            results[p] = min_perturbation_convex(policy, reg, q, X[p], norm)
        return results  # type: ignore[return-value]
    per_chunk = max(1, _CHUNK_ELEMENTS // max(1, len(reg) * len(policy.inputs)))
    for start in range(0, len(rest), per_chunk):
        rows = rest[start:start + per_chunk]
        radius, witness, leaf = _linf_chunk(policy, reg, q, X[rows])
        hit = leaf >= 0
        values = np.full(len(rows), np.nan)
        if hit.any():
            values[hit] = evaluate(policy, witness[hit])[:, q.output]
            if not (np.array_equal(leaf_index(policy, witness[hit]), leaf[hit])
                    and _outside(q, values[hit]).all()):
                raise RuntimeError("a perturbation witness failed its replay (please report)")
        for k, p in enumerate(rows):
            results[p] = (Perturbation(float(radius[k]), tuple(witness[k].tolist()),
                                       int(leaf[k]), float(values[k]), norm, _method(norm))
                          if hit[k] else Perturbation(None, None, None, None, norm,
                                                      _method(norm)))
    return results  # type: ignore[return-value]


def _method(norm: str) -> str:
    if norm == "inf":
        return "L∞ closed form per leaf (exact), witness replayed"
    kind = "LP" if norm == "1" else "SOCP"
    return f"cvxpy per leaf ({kind}), solver tolerance; witness replayed"

