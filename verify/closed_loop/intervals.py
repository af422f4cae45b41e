"""Interval reachability of the closed loop (``method="intervals"``): sound, incomplete, fast.

Boxes are propagated through the leaf regions: each leaf's affine closed loop over its part
of the box, transforms by a mean-value slope bound, float rounding padded outward. "safe" is
a proof; a failure of the boxes is "unknown" unless a simulated corner of X0 replays a
violation ("unsafe"). The boxes also bound every step's variables for ``bmc``.
"""

from __future__ import annotations

import math
import time
from fractions import Fraction

import numpy as np

from icct.ir import Policy, Transform, in_domain

from ..expressions import And, Compare, Const, Formula, Or, holds
from ..plants import Plant
from ..regions import regions
from ..rounding import deployed
from .common import ClosedLoopResult, falsify

_U = 2.0**-53
_TINY = 2.0**-1074
_PAD = 1e-12  # relative outward padding of one interval step (float64 error is ~1e-15)


def _slope(t: Transform, a: float, b: float) -> tuple[float, float]:
    """Bounds on secant slopes of the transform between leaf values in [a, b]."""
    if t.kind == "identity":
        return 1.0, 1.0
    low, high = t.ends()
    if t.kind == "clip":
        if a > low and b < high:
            return 1.0, 1.0
        return (0.0, 0.0) if b < low or a > high else (0.0, 1.0)
    half = 0.5 * (high - low)
    near = 0.0 if a <= 0 <= b else min(abs(a), abs(b))
    far = max(abs(a), abs(b))
    return half * (1 - math.tanh(far) ** 2) * (1 - 1e-9), half * (1 - math.tanh(near) ** 2)


def obs_box(plant: Plant, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A box containing the doubles observed from any state in [lo, hi]."""
    mid, rad = (lo + hi) / 2, (hi - lo) / 2
    o_mid = plant.C @ mid + plant.d
    o_rad = np.abs(plant.C) @ rad
    o_lo, o_hi = o_mid - o_rad, o_mid + o_rad
    o_err = _PAD * (np.abs(o_mid) + o_rad) + _U * np.maximum(np.abs(o_lo), np.abs(o_hi))
    return o_lo - o_err - _TINY, o_hi + o_err + _TINY


def leaf_value_range(
    policy: Policy, o_lo: np.ndarray, o_hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on every output's float leaf value for inputs in [o_lo, o_hi] (padded well
    beyond the leaf rounding bound)."""
    R = regions(policy, _bounds(policy, o_lo, o_hi))
    zl, zh = np.maximum(R.lo, o_lo), np.minimum(R.hi, o_hi)  # (L, n)
    c_lo = np.where(R.coef > 0, R.coef * zl[:, None, :], R.coef * zh[:, None, :])
    c_hi = np.where(R.coef > 0, R.coef * zh[:, None, :], R.coef * zl[:, None, :])
    u_lo = (R.bias + c_lo.sum(axis=2)).min(axis=0)
    u_hi = (R.bias + c_hi.sum(axis=2)).max(axis=0)
    size = np.abs(R.bias).max(axis=0) + (
        np.abs(R.coef) * np.maximum(np.abs(zl), np.abs(zh))[:, None, :]
    ).sum(axis=2).max(axis=0)
    pad = 1e-9 * size + 1e-300
    return u_lo - pad, u_hi + pad


def _bounds(policy: Policy, lo: np.ndarray, hi: np.ndarray) -> dict[str, tuple[float, float]]:
    return {inp.name: (float(a), float(b)) for inp, a, b in zip(policy.inputs, lo, hi, strict=True)}


def _step_box(
    policy: Policy, plant: Plant, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | str:
    """The box of successors of the box [lo, hi], or why it cannot be computed."""
    C, d = plant.C, plant.d
    o_lo, o_hi = obs_box(plant, lo, hi)
    if not in_domain(policy, o_lo) or not in_domain(policy, o_hi):
        return "the observation box leaves the policy's domain"
    R = regions(policy, _bounds(policy, o_lo, o_hi))
    out_lo, out_hi = np.full(plant.n, math.inf), np.full(plant.n, -math.inf)
    for r in range(len(R)):
        xl, xh = lo.copy(), hi.copy()
        for row in range(C.shape[0]):  # tighten x where an observation is one state
            nz = np.flatnonzero(C[row])
            if len(nz) == 1 and C[row, nz[0]] == 1.0 and d[row] == 0.0:
                j = nz[0]
                slack = _U * max(abs(R.lo[r, row]), abs(R.hi[r, row])) + _TINY
                xl[j] = max(xl[j], R.lo[r, row] - slack)
                xh[j] = min(xh[j], R.hi[r, row] + slack)
        if (xl > xh).any():
            continue
        zl = np.maximum(R.lo[r], o_lo)
        zh = np.minimum(R.hi[r], o_hi)
        box = _leaf_successor(policy, plant, R.coef[r], R.bias[r], zl, zh, xl, xh)
        out_lo, out_hi = np.minimum(out_lo, box[0]), np.maximum(out_hi, box[1])
    return out_lo, out_hi


def _leaf_successor(
    policy: Policy,
    plant: Plant,
    K: np.ndarray,
    b: np.ndarray,
    zl: np.ndarray,
    zh: np.ndarray,
    xl: np.ndarray,
    xh: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """x⁺ over one leaf: u = b + K z, y = f(u_c) + s (u − u_c) with s a secant slope."""
    zc, zr = (zl + zh) / 2, (zh - zl) / 2
    u_c = b + K @ zc
    u_r = np.abs(K) @ zr
    zmag = np.maximum(np.abs(zl), np.abs(zh))
    k = (K != 0).sum(axis=1)
    eps = 2 * (k + 1) * _U * (np.abs(b) + np.abs(K) @ zmag) + 2 * (k + 1) * _TINY
    obs_err = np.abs(K) @ (_U * zmag + _TINY)  # z is the double nearest C x + d
    gain = np.zeros_like(K)
    const = np.zeros(len(b))
    err = np.zeros(len(b))
    for j, out in enumerate(policy.outputs):
        a_, b_ = u_c[j] - u_r[j] - eps[j] - obs_err[j], u_c[j] + u_r[j] + eps[j] + obs_err[j]
        s_lo, s_hi = _slope(out.transform, a_, b_)
        s_m, s_r = (s_lo + s_hi) / 2, (s_hi - s_lo) / 2
        f_c = deployed(out.transform, float(u_c[j]))
        f_pad = 0.0
        if out.transform.kind == "tanh_affine":
            t_low, t_high = out.transform.ends()
            f_pad = 2e-12 * (abs(t_low) + abs(t_high))
        gain[j] = s_m * K[j]  # y ≈ f_c + s_m·(K (C x + d) + b − u_c)
        const[j] = f_c + s_m * (b[j] - u_c[j])
        err[j] = s_r * (b_ - a_) / 2 + s_m * (eps[j] + obs_err[j]) + f_pad
    M = plant.A + plant.B @ gain @ plant.C
    e = plant.c + plant.B @ (const + gain @ plant.d)
    xc, xr = (xl + xh) / 2, (xh - xl) / 2
    centre = M @ xc + e
    radius = np.abs(M) @ xr + np.abs(plant.B) @ err
    pad = _PAD * (np.abs(M) @ np.abs(xc) + np.abs(e) + radius) + _TINY
    return centre - radius - pad, centre + radius + pad


def box_safe(f: Formula, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Every point of the box satisfies ``f`` (sound; a disjunction must hold as one)."""
    if isinstance(f, Const):
        return f.value
    if isinstance(f, And):
        return all(box_safe(a, lo, hi) for a in f.args)
    if isinstance(f, Or):
        return any(box_safe(a, lo, hi) for a in f.args)
    assert isinstance(f, Compare)
    if f.op == "==":
        return all(lo[i] == hi[i] for (_, i), _ in f.lin.terms) and holds(
            f, {("x", i): Fraction(float(lo[i])) for i in range(len(lo))}
        )
    worst = f.lin.const + sum(
        (c * Fraction(float(hi[i] if c > 0 else lo[i])) for (_, i), c in f.lin.terms), Fraction(0)
    )
    return worst <= 0 if f.op == "<=" else worst < 0


def reach(
    policy: Policy, plant: Plant, init: tuple[np.ndarray, np.ndarray], horizon: int
) -> tuple[list[tuple[np.ndarray, np.ndarray]], str | None]:
    """Boxes containing every state at steps 0..k (k = horizon unless a step could not be
    bounded; then the reason). Sound but incomplete (an over-approximation)."""
    plant = plant.bind(policy)
    boxes = [(np.asarray(init[0], float), np.asarray(init[1], float))]
    for _ in range(horizon):
        nxt = _step_box(policy, plant, *boxes[-1])
        if isinstance(nxt, str):
            return boxes, nxt
        boxes.append(nxt)
    return boxes, None


def intervals(
    policy: Policy, plant: Plant, init: tuple[np.ndarray, np.ndarray], safe: Formula, horizon: int
) -> ClosedLoopResult:
    """Safety by interval propagation: "safe" is a proof; otherwise the corners and the
    centre of X0 are simulated, and a violating one is "unsafe" (replayed), else unknown."""
    start = time.perf_counter()
    method = "intervals: box propagation through leaf regions (sound but incomplete)"
    plant = plant.bind(policy)
    boxes, why = reach(policy, plant, init, horizon)
    for k, (lo, hi) in enumerate(boxes):
        if not box_safe(safe, lo, hi):
            why = f"the box at step {k} is not inside the safe set"
            break
    else:
        if why is None:
            return ClosedLoopResult("safe", method, None, None, None, time.perf_counter() - start)
        k = len(boxes) - 1
    found = falsify(policy, plant, init, safe, horizon)
    if found is not None:
        return ClosedLoopResult(
            "unsafe", method + "; counterexample by simulation", *found, time.perf_counter() - start
        )
    return ClosedLoopResult("unknown", method, None, k, why, time.perf_counter() - start)
