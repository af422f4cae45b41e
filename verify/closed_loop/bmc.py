"""Bounded model checking of the closed loop with z3 (``method="bmc"``).

The plant is exact rational arithmetic on its float64 matrices. The controller is the
float64 IR treated as ``verify.smt`` does: each observation is the double nearest the real
``C x + d`` (a real within relative 2⁻⁵³, kept out of the split-threshold gaps that hold no
double), each linear leaf's float value lies within its rounding bound ε of the exact value
(one bound per output, ``Encoding(uniform_rounding=True)``), and identity/clip are exact.
tanh_affine is enclosed soundly by chords and tangents of tanh on fixed segments (assuming
the C library's tanh within 1e-12 of the real one), so with it "safe" is still a proof but a
violation may be spurious. "safe" therefore proves the property for the real-arithmetic
plant driven by the float64 controller. A violation is a candidate: its initial state,
rounded to doubles, is simulated in float64 with ``icct.ir.evaluate`` and reported as
"unsafe" only when that simulated trajectory violates too; otherwise z3 is asked for a
violation by a margin, and if none replays the answer is "unknown" with the reason.
Interval boxes (``verify.closed_loop.intervals.reach``) are added as constraints: they
prune z3's search, and a check the boxes already decide is skipped.
"""

from __future__ import annotations

import functools
import itertools
import math
import time
from collections.abc import Callable, Sequence
from fractions import Fraction

import numpy as np
import z3

from icct.ir import Policy, Transform, declared_domain, in_domain

from ..expressions import And, Compare, Const, Formula, Or, nnf
from ..plants import Plant
from ..smt import Encoding, Unsupported, pow2_up, real
from .common import ClosedLoopResult, Status, replay
from .intervals import box_safe, leaf_value_range, obs_box, reach

_U = Fraction(1, 2**53)
_TINY = Fraction(1, 2**1074)
MARGIN = Fraction(1, 10**6)  # a violation by this much survives float64 replay
_TANH_PAD = Fraction(1, 10**12)  # assumed bound on |math.tanh - tanh|, and slope rounding
_BREAKS = (
    0.0,
    0.125,
    0.25,
    0.375,
    0.5,
    0.625,
    0.75,
    0.875,
    1.0,
    1.25,
    1.5,
    1.75,
    2.0,
    2.5,
    3.0,
    4.0,
    5.0,
    7.0,
    10.0,
)


def _deployed(enc: Encoding, j: int, u_range: tuple[float, float] | None) -> z3.ArithRef:
    """Output j as applied to the plant (tanh_affine: enclosed, see ``_tanh``, on the
    segments meeting ``u_range``, a sound range of its float leaf value)."""
    t = enc.policy.outputs[j].transform
    if t.kind != "tanh_affine":
        return enc.output(j)
    w, y = z3.Real(f"w{enc.tag}_{j}"), z3.Real(f"y{enc.tag}_{j}")
    enc.constraints += [_tanh(enc.float_value(j), w, u_range), *_affine(t, w, y)]
    return y


def _segments() -> list[tuple[float, float]]:
    pts = sorted({-b for b in _BREAKS} | set(_BREAKS))
    return [(-math.inf, pts[0]), *itertools.pairwise(pts), (pts[-1], math.inf)]


def _tanh(u: z3.ArithRef, w: z3.ArithRef, u_range: tuple[float, float] | None) -> z3.BoolRef:
    """w = tanh(u), enclosed: on each segment between breakpoints, tanh lies above its
    chord and below its tangents where concave (u >= 0), the reverse where convex."""
    pad = real(_TANH_PAD)
    cases = []
    for a, b in _segments():
        if u_range is not None and (b < u_range[0] or a > u_range[1]):
            continue
        if math.isinf(a):  # (-inf, b], convex: below tanh(b), above the tangent at b
            tb, sb = real(math.tanh(b)), real(1 - math.tanh(b) ** 2)
            cases.append(
                z3.And(u <= real(b), w <= tb + pad, w >= -1, w >= tb + sb * (u - real(b)) - pad)
            )
            continue
        if math.isinf(b):
            ta, sa = real(math.tanh(a)), real(1 - math.tanh(a) ** 2)
            cases.append(
                z3.And(u >= real(a), w >= ta - pad, w <= 1, w <= ta + sa * (u - real(a)) + pad)
            )
            continue
        fa, fb = math.tanh(a), math.tanh(b)
        ra, rb = real(a), real(b)
        chord = (Fraction(fb) - Fraction(fa)) / (Fraction(b) - Fraction(a))
        side = 1 if a >= 0 else -1  # concave: tangents above, chord below
        tangents = [real(f) + real(1 - f * f) * (u - r) for f, r in ((fa, ra), (fb, rb))]
        line = real(fa) + real(chord) * (u - ra)
        sp = side * pad
        cases.append(
            z3.And(
                u >= ra,
                u <= rb,
                w >= real(fa) - pad,
                w <= real(fb) + pad,
                *[(w <= t + sp) if side > 0 else (w >= t + sp) for t in tangents],
                (w >= line - sp) if side > 0 else (w <= line - sp),
            )
        )
    return z3.Or(cases)


def _affine(t: Transform, w: z3.ArithRef, y: z3.ArithRef) -> list[z3.BoolRef]:
    """y = low + 0.5·(w + 1)·(high − low), widened by the float error of those 4 ops."""
    low, high = map(Fraction, t.ends())
    pad = Fraction(16, 2**53) * (abs(low) + abs(high) + abs(high - low))
    exact = real(low) + real(Fraction(1, 2) * (high - low)) * (w + 1)
    return [y >= exact - real(pad), y <= exact + real(pad)]


def _lin(vals: Sequence[z3.ArithRef], row: np.ndarray, const: float) -> z3.ArithRef:
    expr: z3.ArithRef = real(float(const))
    for v, a in zip(vals, row, strict=True):
        if a != 0:
            expr = expr + real(float(a)) * v
    return expr


def _z3(f: Formula, xs: Sequence[z3.ArithRef], margin: Fraction) -> z3.BoolRef:
    """A formula over state variables (negation normal form) as z3, each inequality
    holding by ``margin``."""
    if isinstance(f, Const):
        return z3.BoolVal(f.value)
    if isinstance(f, And):
        return z3.And([_z3(a, xs, margin) for a in f.args])
    if isinstance(f, Or):
        return z3.Or([_z3(a, xs, margin) for a in f.args])
    assert isinstance(f, Compare)
    e: z3.ArithRef = real(f.lin.const)
    for (_, i), c in f.lin.terms:
        e = e + real(c) * xs[i]
    if f.op == "==":
        return e == 0
    return e + real(margin) <= 0 if (f.op == "<=" or margin) else e < 0


def _outside_domain(policy: Policy, z: Sequence[z3.ArithRef], margin: Fraction) -> z3.BoolRef:
    out = []
    for v, inp in zip(z, policy.inputs, strict=True):
        if inp.low is not None:
            out.append(v <= real(inp.low) - real(margin) if margin else v < real(inp.low))
        if inp.high is not None:
            out.append(v >= real(inp.high) + real(margin) if margin else v > real(inp.high))
    return z3.Or(out) if out else z3.BoolVal(False)


def _method(policy: Policy) -> str:
    kinds = {o.transform.kind for o in policy.outputs}
    tail = (
        "; tanh_affine enclosed by chords/tangents: a violation may be spurious"
        if "tanh_affine" in kinds
        else "; transforms exact"
    )
    return (
        "bmc: z3 linear real arithmetic, exact rational plant, float64 controller "
        "(observations rounded, leaf rounding bounded)" + tail
    )


def bmc(
    policy: Policy,
    plant: Plant,
    init: tuple[np.ndarray, np.ndarray],
    safe: Formula,
    horizon: int,
    *,
    timeout: float = 60.0,
    prune: bool = True,
) -> ClosedLoopResult:
    """Bounded model checking of ``safe`` for ``horizon`` steps from the box ``init``
    (plant bound to the policy). Incremental: step k's violation is sought under the
    assumption that steps < k are fine, so the first violating step is found."""
    start = time.perf_counter()
    plant = plant.bind(policy)
    method = _method(policy)

    deadline = start + timeout

    def result(
        status: Status,
        traj: np.ndarray | None = None,
        step: int | None = None,
        reason: str | None = None,
    ) -> ClosedLoopResult:
        return ClosedLoopResult(status, method, traj, step, reason, time.perf_counter() - start)

    def verdict(found: tuple[Status, np.ndarray | None, str], k: int) -> ClosedLoopResult:
        status, traj, reason = found  # unsafe: the replay's own first violating step
        return result(status, traj, k if traj is None else len(traj) - 1, reason)

    # Interval boxes (sound) bound every step's variables: added as constraints they
    # prune z3's search, and a check the boxes already decide is skipped (``prune``).
    boxes = reach(policy, plant, init, horizon)[0] if prune else []
    solver = z3.SolverFor("QF_LRA")
    x = [z3.Real(f"s0_{i}") for i in range(plant.n)]
    neg_safe = nnf(safe, True)
    for k in range(horizon + 1):
        box = boxes[k] if k < len(boxes) else None
        lo, hi = init if k == 0 else box if box is not None else (None, None)
        if lo is not None and hi is not None:
            for v, a, b in zip(x, lo, hi, strict=True):
                solver.add(v >= real(float(a)), v <= real(float(b)))
        if box is None or not box_safe(safe, *box):
            found = _violation(
                solver,
                policy,
                plant,
                safe,
                functools.partial(_z3, neg_safe, list(x)),
                horizon,
                deadline,
                f"state at step {k}",
            )
            if found is not None:
                return verdict(found, k)
        if k == horizon:
            return result("safe")
        solver.add(_z3(nnf(safe), x, Fraction(0)))
        obs = [_lin(x, plant.C[r], plant.d[r]) for r in range(plant.C.shape[0])]
        z = [z3.Real(f"o{k}_{r}") for r in range(len(obs))]
        o_box = obs_box(plant, *box) if box is not None else None
        for r, (zr, o) in enumerate(zip(z, obs, strict=True)):
            if o_box is not None:  # |z − o| <= u·max|o| + tiny, rounded up to a power of 2
                gap = real(
                    pow2_up(
                        Fraction(_U) * Fraction(float(max(abs(o_box[0][r]), abs(o_box[1][r]))))
                        + Fraction(_TINY)
                    )
                )
                solver.add(zr - o <= gap, o - zr <= gap)
            else:
                mag = z3.If(o >= 0, o, -o)
                solver.add(
                    zr - o <= real(_U) * mag + real(_TINY), o - zr <= real(_U) * mag + real(_TINY)
                )
        inside = o_box is not None and in_domain(policy, o_box[0]) and in_domain(policy, o_box[1])
        if not inside:
            found = _violation(
                solver,
                policy,
                plant,
                safe,
                functools.partial(_outside_domain, policy, z),
                horizon,
                deadline,
                f"observation at step {k}",
            )
            if found is not None:
                return verdict(found, k)
        enc = Encoding(policy, declared_domain(policy), inputs=z, tag=str(k), uniform_rounding=True)
        u_range = leaf_value_range(policy, *o_box) if inside and o_box is not None else None
        try:
            y = [
                _deployed(enc, j, None if u_range is None else (u_range[0][j], u_range[1][j]))
                for j in range(len(policy.outputs))
            ]
        except Unsupported as exc:
            return result("unknown", None, k, str(exc))
        solver.add(*enc.constraints)
        nxt = [z3.Real(f"s{k + 1}_{i}") for i in range(plant.n)]
        for i, v in enumerate(nxt):
            solver.add(v == _lin(x, plant.A[i], plant.c[i]) + _lin(y, plant.B[i], 0.0))
        x = nxt
    raise AssertionError("unreachable")


def _violation(
    solver: z3.Solver,
    policy: Policy,
    plant: Plant,
    safe: Formula,
    bad: Callable[[Fraction], z3.BoolRef],
    horizon: int,
    deadline: float,
    what: str,
) -> tuple[Status, np.ndarray | None, str] | None:
    """None when ``bad`` (a function of the margin) is unsat under the solver's
    constraints; otherwise the replayed verdict."""
    x0 = [z3.Real(f"s0_{i}") for i in range(plant.n)]
    candidate = False
    for margin in (Fraction(0), MARGIN):
        remaining = deadline - time.perf_counter()
        if remaining <= 0:
            return "unknown", None, f"timeout before deciding the {what}"
        solver.push()
        solver.add(bad(margin))
        solver.set("timeout", max(1, int(remaining * 1000)))
        verdict = solver.check()
        if verdict == z3.sat:
            model = solver.model()
            start = [_as_float(model.eval(v, model_completion=True)) for v in x0]
        solver.pop()
        if verdict == z3.unknown:
            return "unknown", None, f"z3 gave up on the {what}: {solver.reason_unknown()}"
        if verdict == z3.unsat:
            if margin == 0:
                return None
            return (
                "unknown",
                None,
                (
                    f"the {what} can violate in real arithmetic but not by "
                    f"{float(MARGIN)}, and the candidate did not replay "
                    "in float64"
                ),
            )
        found = replay(policy, plant, safe, start, horizon)
        if found is not None:
            return "unsafe", found[0], found[2] + " (replayed in float64)"
        candidate = True
    assert candidate
    return (
        "unknown",
        None,
        (
            f"z3 found a violation of the {what} (by {float(MARGIN)}) "
            "that does not replay in float64: the tanh enclosure or the "
            "rounding bounds over-approximate"
        ),
    )


def _as_float(v: z3.ExprRef) -> float:
    return float(Fraction(v.numerator_as_long(), v.denominator_as_long()))
