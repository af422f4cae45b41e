"""Switching analysis: how far each output jumps where two leaf regions meet.

A tree controller is discontinuous on the faces between neighbouring leaves; an actuator
sees the jump. Two leaves are neighbours when, for one input, one region ends at a double
and the other begins at the next double (the split between them), and on every other
input their intervals overlap: that overlap is the shared face. Crossing the face at a
point z moves the split input by one ulp and changes the output from y_A(z) to y_B(z').

Within the face both leaf values are linear in the shared coordinates, so their
difference u_B − u_A is extreme at a face vertex: the jump of the leaf value is exact.
For the deployed output the jump is T(u_B) − T(u_A); with an identity transform that is
the same exact vertex answer. With clip or tanh_affine the largest deployed jump need not
sit at a vertex, so the result gives the jump attained at the vertex that maximizes the
leaf-value jump (a real witness) and an upper bound T(max u_B) − T(min u_A) (and the
same for downward jumps); ``exact`` says whether they coincide.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from icct.ir import Box, IRError, Policy, evaluate
from icct.ir.boxes import Bounds

from .regions import Regions, regions
from .rounding import deployed


@dataclass(frozen=True)
class Jump:
    """The largest change of one output across the face between two leaves."""

    output: str
    low_leaf: int  # the leaf on the low side of the split input
    high_leaf: int
    feature: str  # the input the face is orthogonal to
    at: float  # the last double on the low side (the high side starts at the next one)
    jump: float  # largest |y_high − y_low| attained on the face (at ``witness``)
    bound: float  # an upper bound on the jump (== jump when ``exact``)
    exact: bool
    witness: tuple[float, ...]  # the point on the low side; the high side is one ulp up


def _extreme(c: np.ndarray, lo: np.ndarray, hi: np.ndarray, upward: bool) -> np.ndarray:
    s = c if upward else -c
    return np.where(s > 0, hi, np.where(s < 0, lo, np.clip(0.0, lo, hi)))


def _pair_jumps(policy: Policy, reg: Regions, a: int, b: int, i: int) -> list[Jump]:
    """Jumps of every output across the face where leaf row a (low side of input i) meets
    leaf row b (high side)."""
    lo = np.maximum(reg.lo[a], reg.lo[b])
    hi = np.minimum(reg.hi[a], reg.hi[b])
    lo[i] = hi[i] = reg.hi[a, i]
    up = math.nextafter(reg.hi[a, i], math.inf)
    jumps = []
    for j, out in enumerate(policy.outputs):
        ca, cb = reg.coef[a, j], reg.coef[b, j]
        # u_B(z') − u_A(z) with z'_i = up, z_i = at: linear in the shared coordinates
        diff = cb - ca
        diff[i] = 0.0
        best: tuple[float, tuple[float, ...]] | None = None
        for upward in (True, False):
            z = _extreme(diff, lo, hi, upward)
            z_high = z.copy()
            z_high[i] = up
            y_low = float(evaluate(policy, z)[j])
            y_high = float(evaluate(policy, z_high)[j])
            size = abs(y_high - y_low)
            if best is None or size > best[0]:
                best = (size, tuple(float(v) for v in z))
        assert best is not None
        t = out.transform
        if t.kind == "identity":
            bound, exact = best[0], True
        else:
            ua = [
                float(evaluate(policy, _extreme(ca, lo, hi, s), raw=True)[j]) for s in (True, False)
            ]
            zb_max, zb_min = _extreme(cb, lo, hi, True), _extreme(cb, lo, hi, False)
            zb_max[i] = zb_min[i] = up
            ub = [
                float(evaluate(policy, zb_max, raw=True)[j]),
                float(evaluate(policy, zb_min, raw=True)[j]),
            ]
            bound = max(
                deployed(t, ub[0]) - deployed(t, ua[1]), deployed(t, ua[0]) - deployed(t, ub[1])
            )
            exact = bound == best[0]
        jumps.append(
            Jump(
                out.name,
                int(reg.leaf[a]),
                int(reg.leaf[b]),
                policy.inputs[i].name,
                float(reg.hi[a, i]),
                best[0],
                max(bound, best[0]),
                exact,
                best[1],
            )
        )
    return jumps


def switching(policy: Policy, box: Box | Bounds | None = None) -> tuple[Jump, ...]:
    """Every pair of neighbouring leaves in ``box`` ∩ domain and each output's jump across
    their shared face, largest jumps first."""
    if policy.is_discrete:
        raise IRError("switching analysis measures output jumps; this policy is discrete")
    reg = regions(policy, box)
    out: list[Jump] = []
    for a in range(len(reg)):
        with np.errstate(over="ignore"):  # past the largest double: inf, touching nothing
            nxt = np.nextafter(reg.hi[a], np.inf)  # (n,)
        touches = reg.lo == nxt  # (L, n): b starts right after a ends, per input
        overlaps = np.maximum(reg.lo, reg.lo[a]) <= np.minimum(reg.hi, reg.hi[a])
        for b, i in zip(*np.nonzero(touches), strict=True):
            others = np.delete(overlaps[b], i)
            if others.all():
                out.extend(_pair_jumps(policy, reg, a, int(b), int(i)))
    out.sort(key=lambda j: (-j.jump, j.output, j.low_leaf, j.high_leaf))
    return tuple(out)
