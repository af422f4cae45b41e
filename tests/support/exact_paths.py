"""The exact paths the fast ones replaced, kept verbatim as oracles for the bit-equality
tests (``tests/verify/test_verify_fast_paths.py``): what ``verify.regions.regions``,
``verify.ranges.output_range`` and the L∞ ``verify.robustness.min_perturbation_batch``
computed before they answered from arrays built once per policy.

- regions: the node-by-node float walk of every region (``verify.regions._walk_nodes``
  is that walk, unchanged), not the domain's leaves clipped to the box;
- output_range: one region at a time (``verify.ranges._region_ranges``, unchanged);
- L∞ robustness: the closed form and bisection over every (point, leaf) pair of a chunk
  (below, as it was).
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from icct.ir import (
    Box,
    Policy,
    apply_transform,
    domain_box,
    evaluate,
    evaluate_in_leaves,
    leaf_index,
    leaf_table,
)
from icct.ir.boxes import Bounds
from verify.perturbation import Perturbation, Query, method_text, outside
from verify.ranges import OutputRange, _region_ranges, nan_witness
from verify.regions import Regions, _as_arrays, _walk_nodes, float_box
from verify.robustness import (
    _BRACKET,
    _CHUNK_ELEMENTS,
    _GRID,
    _GRID_ROWS,
    DBL_MAX,
    _points,
    _query,
)

EPS = sys.float_info.epsilon


def walked_regions(policy: Policy, box: Box | Bounds | None = None) -> Regions:
    """The regions of ``box`` by walking the tree node by node with that box."""
    region = domain_box(policy, box)
    start = float_box(region)
    if (start.lo <= start.hi).all():
        ids, lo, hi, olo, ohi = _walk_nodes(policy, start)
    else:
        ids, lo, hi, olo, ohi = _as_arrays([], len(start.lo))
    forms = leaf_table(policy)
    rows = np.array([forms.row[i] for i in ids], dtype=np.intp)
    return Regions(
        np.array(ids, dtype=np.intp),
        lo,
        hi,
        olo,
        ohi,
        forms.bias[rows],
        forms.coef[rows],
        tuple(forms.terms[r] for r in rows.tolist()),
    )


def exact_output_range(
    policy: Policy,
    box: Box | Bounds | None = None,
) -> tuple[OutputRange, ...]:
    """output_range as computed before: leaf region by leaf region of the walked box."""
    return _region_ranges(policy, walked_regions(policy, box))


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

    def __init__(self, reg: Regions, q: Query, X: np.ndarray, sign: float) -> None:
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

    def rounding(self, t: np.ndarray) -> np.ndarray:
        """(P, L) a bound on the float64 leaf sum's rounding within t of each point: the
        left-to-right sum of k terms is off by at most (k + 2)·eps of the terms' magnitudes,
        plus half the smallest subnormal per (maybe underflowing) product."""
        k = max((len(out) for row in self.reg.terms for out in row), default=0)
        acoef = np.zeros(self.c.shape[1:])  # (L, n): a feature may appear in two terms
        for r, row in enumerate(self.reg.terms):
            for f, coef in row[self.q.output]:
                acoef[r, f] += abs(coef)
        with np.errstate(over="ignore", invalid="ignore"):
            step = t[:, None, None]
            reach = np.maximum(
                np.abs(np.clip(self.x - step, self.lo, self.hi)),
                np.abs(np.clip(self.x + step, self.lo, self.hi)),
            )
            mag = np.where(self.mov, reach, np.abs(self.x))
            total = np.abs(self.reg.bias[None, :, self.q.output]) + (acoef[None] * mag).sum(axis=2)
            return (k + 2) * EPS * total + (k + 1) * 2.0**-1074

    def crossing(self, threshold: float | np.ndarray) -> np.ndarray:
        """Real-arithmetic smallest t >= d where the leaf's extreme reaches ``threshold``
        (in sign-adjusted leaf-value units); inf where it never does."""
        c, lo, hi, x = self.c, self.lo, self.hi, self.x
        with np.errstate(over="ignore", invalid="ignore"):
            t0 = self.d[..., None]  # the radius-d box touches the leaf: start there
            v0 = np.where(c > 0, np.minimum(hi, x + t0), np.maximum(lo, x - t0))
            fixed_part = np.where(self.mov, 0.0, c * x).sum(axis=2)
            val = (
                self.sign * self.reg.bias[None, :, self.q.output]
                + fixed_part
                + np.where(self.mov, c * v0, 0.0).sum(axis=2)
            )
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


def _deployed_outside(policy: Policy, q: Query, V: np.ndarray) -> np.ndarray:
    flat = V.reshape(-1, V.shape[-1])
    return outside(q, evaluate(policy, flat)[:, q.output]).reshape(V.shape[:-1])


def _linf_chunk(
    policy: Policy, reg: Regions, q: Query, X: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
        saturate = np.maximum(
            side.d,
            np.where(
                np.abs(side.c) > 0, np.where(side.c > 0, side.hi - side.x, side.x - side.lo), 0.0
            ).max(axis=2),
        )
        tstar = np.where(np.isfinite(tstar), tstar, saturate)  # rounding: real misses, float hits
        tstar = np.where(feasible, tstar, np.inf)
        low_t = tstar.min(axis=1, initial=np.inf)
        candidates = feasible & (tstar <= low_t[:, None] * (1 + 1e-9) + 1e-300)
        p_idx, r_idx = np.nonzero(candidates)
        radius, witness = _bisect(
            policy, q, side, p_idx, r_idx, tstar[p_idx, r_idx], saturate[p_idx, r_idx]
        )
        # t* is real arithmetic: where the float leaf sum rounds, a float radius can exceed
        # the best t*; then every other pair nearer than that radius whose crossing with
        # the threshold lowered by the sum's rounding is not beyond it is bisected too
        low_r = np.full(P, np.inf)
        np.minimum.at(low_r, p_idx, radius)
        with np.errstate(over="ignore"):
            near = feasible & ~candidates & (side.d <= (low_r * (1 + 4 * EPS))[:, None])
        if near.any():
            lowered = sign * threshold - 2 * side.rounding(low_r)
            with np.errstate(over="ignore"):
                near &= side.crossing(lowered) * (1 - 2.0**-40) <= low_r[:, None]
            p2, r2 = np.nonzero(near)
            radius2, witness2 = _bisect(policy, q, side, p2, r2, tstar[p2, r2], saturate[p2, r2])
            p_idx, r_idx = np.concatenate([p_idx, p2]), np.concatenate([r_idx, r2])
            radius, witness = np.concatenate([radius, radius2]), np.concatenate([witness, witness2])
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


def _bisect(
    policy: Policy,
    q: Query,
    side: _Leaves,
    p_idx: np.ndarray,
    r_idx: np.ndarray,
    tstar: np.ndarray,
    saturate: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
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
        return outside(q, apply_transform(transform, u))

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


def exact_linf_batch(
    policy: Policy,
    X: Any,
    output: str | int,
    allowed: tuple[float | None, float | None],
    *,
    features: list[str] | None = None,
    domain: Box | Bounds | None = None,
) -> list[Perturbation]:
    """min_perturbation_batch for L∞ as computed before (walked regions, all pairs)."""
    norm = "inf"
    q = _query(policy, output, allowed, features)
    X = _points(policy, X)
    region = domain_box(policy, domain)
    reg = walked_regions(policy, region)
    if nan_witness(reg, q.output) is not None:
        raise ValueError("NaN reachable: the fast path refuses (IRError); so did the exact one")
    results: list[Perturbation | None] = [None] * X.shape[0]
    if len(reg) == 0:
        return [Perturbation(None, None, None, None, norm, method_text(norm))] * X.shape[0]
    # Points already outside the range (inside the region): radius 0, witness the point.
    y0 = evaluate(policy, X)[:, q.output]
    zero = region.contains(X) & outside(q, y0)
    leaf0 = leaf_index(policy, X)
    for p in np.flatnonzero(zero):
        results[p] = Perturbation(
            0.0, tuple(X[p].tolist()), int(leaf0[p]), float(y0[p]), norm, method_text(norm)
        )
    rest = np.flatnonzero(~zero)
    per_chunk = max(1, _CHUNK_ELEMENTS // max(1, len(reg) * len(policy.inputs)))
    for start in range(0, len(rest), per_chunk):
        rows = rest[start : start + per_chunk]
        radius, witness, leaf = _linf_chunk(policy, reg, q, X[rows])
        hit = leaf >= 0
        values = np.full(len(rows), np.nan)
        if hit.any():
            values[hit] = evaluate(policy, witness[hit])[:, q.output]
        for k, p in enumerate(rows):
            results[p] = (
                Perturbation(
                    float(radius[k]),
                    tuple(witness[k].tolist()),
                    int(leaf[k]),
                    float(values[k]),
                    norm,
                    method_text(norm),
                )
                if hit[k]
                else Perturbation(None, None, None, None, norm, method_text(norm))
            )
    return results  # type: ignore[return-value]
