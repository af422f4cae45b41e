"""Bounded-horizon safety of a tree controller in closed loop with a plant model.

Question: from every initial state in a box X0, do the states x_0..x_N satisfy SAFE (linear
constraints over the plant's state names), with every observation fed to the controller
(steps 0..N-1) inside the policy's declared domain (where the controller is specified)?

What is exact (DESIGN.md section 4):

- ``bmc``: z3 over the reals. The plant is exact rational arithmetic on its float64
  matrices. The controller is the float64 IR treated as ``verify.smt`` does: each
  observation is the double nearest the real ``C x + d`` (a real within relative 2⁻⁵³, kept
  out of the split-threshold gaps that hold no double), each linear leaf's float value lies
  within its rounding bound ε of the exact value, and identity/clip are exact. tanh_affine
  is enclosed soundly by chords and tangents of tanh on fixed segments (assuming the C
  library's tanh within 1e-12 of the real one), so with it "safe" is still a proof but a
  violation may be spurious. "safe" therefore proves the property for the real-arithmetic
  plant driven by the float64 controller. A violation is a candidate: its initial state,
  rounded to doubles, is simulated in float64 with ``icct.ir.evaluate`` and reported as
  "unsafe" only when that simulated trajectory violates too; otherwise z3 is asked for a
  violation by a margin, and if none replays the answer is "unknown" with the reason.
- ``intervals``: boxes propagated through the leaf regions (each leaf's affine closed
  loop over its part of the box, transforms by a mean-value slope bound, float rounding
  padded outward). Sound but incomplete: "safe" is a proof, a failure of the boxes is
  "unknown" unless a simulated corner of X0 replays a violation ("unsafe").
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Literal

import numpy as np
import z3

from icct.ir import (
    ConstantLeaf,
    Input,
    LinearLeaf,
    Output,
    Policy,
    Transform,
    declared_domain,
    in_domain,
)
from icct.specs import parse_box

from .expressions import And, Compare, Const, Formula, Or, holds, nnf, parse
from .floats import deployed
from .plants import Plant, PlantError
from .regions import regions
from .smt import Encoding, Unsupported, _real

Status = Literal["safe", "unsafe", "unknown"]
_U = 2.0**-53
_TINY = 2.0**-1074
MARGIN = Fraction(1, 10**6)  # a violation by this much survives float64 replay
_TANH_PAD = Fraction(1, 10**12)  # assumed bound on |math.tanh - tanh|, and slope rounding
_BREAKS = (0.0, 0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875, 1.0, 1.25, 1.5, 1.75, 2.0,
           2.5, 3.0, 4.0, 5.0, 7.0, 10.0)
_PAD = 1e-12  # relative outward padding of one interval step (float64 error is ~1e-15)


@dataclass(frozen=True)
class ClosedLoopResult:
    """A verdict, how it was reached, and (unsafe) the replayed float64 trajectory."""

    status: Status
    method: str
    trajectory: np.ndarray | None  # (k+1, n) states x_0..x_k, x_k the first violation
    step: int | None  # first violating step (unsafe), or the step that stayed open (unknown)
    reason: str | None
    seconds: float


def state_policy(plant: Plant) -> Policy:
    """A one-leaf policy whose inputs are the plant's states: the name table for parsing."""
    name = "_".join(("out", *plant.state))
    return Policy(name="state", inputs=tuple(Input(s) for s in plant.state),
                  outputs=(Output(name),), nodes=(ConstantLeaf((0.0,)),))


def parse_safe(plant: Plant, text: str) -> Formula:
    """The safe set, in the property language over the plant's state names."""
    return parse(state_policy(plant), text, where="--safe", allow={"x"})


def parse_init(plant: Plant, spec: str) -> tuple[np.ndarray, np.ndarray]:
    """``name=lo:hi,...`` for every state (closed, finite)."""
    box = parse_box(state_policy(plant), spec)
    missing = [s for s in plant.state if s not in box]
    if missing:
        raise PlantError(f"--init: give bounds for every state (missing: {', '.join(missing)})")
    lo = np.array([box[s][0] if box[s][0] is not None else -math.inf for s in plant.state])
    hi = np.array([box[s][1] if box[s][1] is not None else math.inf for s in plant.state])
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()) or (lo > hi).any():
        raise PlantError("--init: every state needs finite bounds lo <= hi")
    return lo, hi


def first_violation(policy: Policy, plant: Plant, safe: Formula,
                    xs: np.ndarray) -> tuple[int, str] | None:
    """The first step of a float64 trajectory that is unsafe (exactly, on its doubles) or
    whose observation leaves the policy's domain, with what went wrong."""
    for k, x in enumerate(xs):
        if not holds(safe, {("x", i): Fraction(float(v)) for i, v in enumerate(x)}):
            return k, f"state at step {k} is outside the safe set"
        if k < len(xs) - 1 and not in_domain(policy, plant.observe(x)):
            return k, f"observation at step {k} is outside the policy's domain"
    return None


def _replay(policy: Policy, plant: Plant, safe: Formula, x0: Sequence[float],
            horizon: int) -> tuple[np.ndarray, int, str] | None:
    xs = plant.simulate(policy, x0, horizon)
    found = first_violation(policy, plant, safe, xs)
    if found is None:
        return None
    return xs[:found[0] + 1], found[0], found[1]


# ---------------------------------------------------------------- bounded model checking

class _StepEncoding(Encoding):
    """``verify.smt.Encoding`` over given input terms, with step-tagged output variables.

    (smt.Encoding names its variables x0.. and u0..; a ``tag``/``inputs`` parameter there
    would make this adapter unnecessary.)"""

    def __init__(self, policy: Policy, inputs: list[z3.ArithRef], tag: str) -> None:
        super().__init__(policy, declared_domain(policy))
        pairs = list(zip(self.x, inputs, strict=True))
        self.constraints = [z3.substitute(c, *pairs) for c in self.constraints]
        self.x, self.tag = inputs, tag

    def float_value(self, j: int) -> z3.ArithRef:
        """Like smt's, with one bound for every leaf: the largest leaf ε (smt's formula)
        rounded up to a power of two, since a 2⁻¹⁰⁷⁴ term in each constraint (smt's ε)
        makes z3's simplex crawl once steps are chained."""
        key = ("y", j)
        if key not in self._terms:
            exact, _ = self.leaf_value(j)
            eps = _real(_pow2_up(self._max_eps(j)))
            u = z3.Real(f"u{self.tag}_{j}")
            self.constraints += [u >= exact - eps, u <= exact + eps]
            self._terms[key] = u
        return self._terms[key]  # type: ignore[return-value]

    def _max_eps(self, j: int) -> Fraction:
        worst = Fraction(0)
        for node in self.policy.nodes:
            if isinstance(node, LinearLeaf) and node.outputs[j].terms:
                out = node.outputs[j]
                k = len(out.terms)
                size = abs(Fraction(out.bias)) + sum(
                    (abs(Fraction(t.coef)) * Fraction(self._magnitude[t.feature])
                     for t in out.terms), Fraction(0))
                worst = max(worst, 2 * (k + 1) * Fraction(_U) * size
                            + 2 * (k + 1) * Fraction(_TINY))
        return worst

    def deployed(self, j: int, u_range: tuple[float, float] | None) -> z3.ArithRef:
        """Output j as applied to the plant (tanh_affine: enclosed, see ``_tanh``, on the
        segments meeting ``u_range``, a sound range of its float leaf value)."""
        t = self.policy.outputs[j].transform
        if t.kind != "tanh_affine":
            return self.output(j)
        w, y = z3.Real(f"w{self.tag}_{j}"), z3.Real(f"y{self.tag}_{j}")
        self.constraints += [_tanh(self.float_value(j), w, u_range), *_affine(t, w, y)]
        return y


def _pow2_up(q: Fraction) -> Fraction:
    """The smallest power of two >= q (0 for 0)."""
    if q <= 0:
        return Fraction(0)
    e = q.numerator.bit_length() - q.denominator.bit_length()
    p = Fraction(2) ** e
    while p < q:
        p *= 2
    return p


def _segments() -> list[tuple[float, float]]:
    pts = sorted({-b for b in _BREAKS} | set(_BREAKS))
    return [(-math.inf, pts[0]), *itertools.pairwise(pts), (pts[-1], math.inf)]


def _tanh(u: z3.ArithRef, w: z3.ArithRef, u_range: tuple[float, float] | None) -> z3.BoolRef:
    """w = tanh(u), enclosed: on each segment between breakpoints, tanh lies above its
    chord and below its tangents where concave (u >= 0), the reverse where convex."""
    pad = _real(_TANH_PAD)
    cases = []
    for a, b in _segments():
        if u_range is not None and (b < u_range[0] or a > u_range[1]):
            continue
        if math.isinf(a):  # (-inf, b], convex: below tanh(b), above the tangent at b
            tb, sb = _real(math.tanh(b)), _real(1 - math.tanh(b) ** 2)
            cases.append(z3.And(u <= _real(b), w <= tb + pad, w >= -1,
                                w >= tb + sb * (u - _real(b)) - pad))
            continue
        if math.isinf(b):
            ta, sa = _real(math.tanh(a)), _real(1 - math.tanh(a) ** 2)
            cases.append(z3.And(u >= _real(a), w >= ta - pad, w <= 1,
                                w <= ta + sa * (u - _real(a)) + pad))
            continue
        fa, fb = math.tanh(a), math.tanh(b)
        ra, rb = _real(a), _real(b)
        chord = (Fraction(fb) - Fraction(fa)) / (Fraction(b) - Fraction(a))
        side = 1 if a >= 0 else -1  # concave: tangents above, chord below
        tangents = [_real(f) + _real(1 - f * f) * (u - r) for f, r in ((fa, ra), (fb, rb))]
        line = _real(fa) + _real(chord) * (u - ra)
        sp = side * pad
        cases.append(z3.And(
            u >= ra, u <= rb, w >= _real(fa) - pad, w <= _real(fb) + pad,
            *[(w <= t + sp) if side > 0 else (w >= t + sp) for t in tangents],
            (w >= line - sp) if side > 0 else (w <= line - sp)))
    return z3.Or(cases)


def _affine(t: Transform, w: z3.ArithRef, y: z3.ArithRef) -> list[z3.BoolRef]:
    """y = low + 0.5·(w + 1)·(high − low), widened by the float error of those 4 ops."""
    low, high = Fraction(t.low), Fraction(t.high)  # type: ignore[arg-type]
    pad = Fraction(16, 2**53) * (abs(low) + abs(high) + abs(high - low))
    exact = _real(low) + _real(Fraction(1, 2) * (high - low)) * (w + 1)
    return [y >= exact - _real(pad), y <= exact + _real(pad)]


def _lin(vals: Sequence[z3.ArithRef], row: np.ndarray, const: float) -> z3.ArithRef:
    expr: z3.ArithRef = _real(float(const))
    for v, a in zip(vals, row, strict=True):
        if a != 0:
            expr = expr + _real(float(a)) * v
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
    e: z3.ArithRef = _real(f.lin.const)
    for (_, i), c in f.lin.terms:
        e = e + _real(c) * xs[i]
    if f.op == "==":
        return e == 0
    return e + _real(margin) <= 0 if (f.op == "<=" or margin) else e < 0


def _outside_domain(policy: Policy, z: Sequence[z3.ArithRef], margin: Fraction) -> z3.BoolRef:
    out = []
    for v, inp in zip(z, policy.inputs, strict=True):
        if inp.low is not None:
            out.append(v <= _real(inp.low) - _real(margin) if margin else v < _real(inp.low))
        if inp.high is not None:
            out.append(v >= _real(inp.high) + _real(margin) if margin else v > _real(inp.high))
    return z3.Or(out) if out else z3.BoolVal(False)


def _method(policy: Policy) -> str:
    kinds = {o.transform.kind for o in policy.outputs}
    tail = ("; tanh_affine enclosed by chords/tangents: a violation may be spurious"
            if "tanh_affine" in kinds else "; transforms exact")
    return ("bmc: z3 linear real arithmetic, exact rational plant, float64 controller "
            "(observations rounded, leaf rounding bounded)" + tail)


def bmc(policy: Policy, plant: Plant, init: tuple[np.ndarray, np.ndarray], safe: Formula,
        horizon: int, *, timeout: float = 60.0, prune: bool = True) -> ClosedLoopResult:
    """Bounded model checking of ``safe`` for ``horizon`` steps from the box ``init``
    (plant bound to the policy). Incremental: step k's violation is sought under the
    assumption that steps < k are fine, so the first violating step is found."""
    start = time.perf_counter()
    plant = plant.bind(policy)
    method = _method(policy)

    deadline = start + timeout

    def result(status: Status, traj: np.ndarray | None = None, step: int | None = None,
               reason: str | None = None) -> ClosedLoopResult:
        return ClosedLoopResult(status, method, traj, step, reason,
                                time.perf_counter() - start)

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
                solver.add(v >= _real(float(a)), v <= _real(float(b)))
        if box is None or not _box_safe(safe, *box):
            found = _violation(solver, policy, plant, safe,
                               lambda m, xs=x: _z3(neg_safe, xs, m), horizon, deadline,
                               f"state at step {k}")
            if found is not None:
                return verdict(found, k)
        if k == horizon:
            return result("safe")
        solver.add(_z3(nnf(safe), x, Fraction(0)))
        obs = [_lin(x, plant.C[r], plant.d[r]) for r in range(plant.C.shape[0])]
        z = [z3.Real(f"o{k}_{r}") for r in range(len(obs))]
        o_box = _obs_box(plant, *box) if box is not None else None
        for r, (zr, o) in enumerate(zip(z, obs, strict=True)):
            if o_box is not None:  # |z − o| <= u·max|o| + tiny, rounded up to a power of 2
                gap = _real(_pow2_up(Fraction(_U) * Fraction(float(max(
                    abs(o_box[0][r]), abs(o_box[1][r])))) + Fraction(_TINY)))
                solver.add(zr - o <= gap, o - zr <= gap)
            else:
                mag = z3.If(o >= 0, o, -o)
                solver.add(zr - o <= _real(_U) * mag + _real(_TINY),
                           o - zr <= _real(_U) * mag + _real(_TINY))
        inside = o_box is not None and in_domain(policy, o_box[0]) and in_domain(policy,
                                                                                 o_box[1])
        if not inside:
            found = _violation(solver, policy, plant, safe,
                               lambda m, zs=z: _outside_domain(policy, zs, m), horizon,
                               deadline, f"observation at step {k}")
            if found is not None:
                return verdict(found, k)
        enc = _StepEncoding(policy, z, str(k))
        u_range = _leaf_value_range(policy, *o_box) if inside and o_box is not None else None
        try:
            y = [enc.deployed(j, None if u_range is None else (u_range[0][j], u_range[1][j]))
                 for j in range(len(policy.outputs))]
        except Unsupported as exc:
            return result("unknown", None, k, str(exc))
        solver.add(*enc.constraints)
        nxt = [z3.Real(f"s{k + 1}_{i}") for i in range(plant.n)]
        for i, v in enumerate(nxt):
            solver.add(v == _lin(x, plant.A[i], plant.c[i]) + _lin(y, plant.B[i], 0.0))
        x = nxt
    raise AssertionError("unreachable")


def _violation(solver: z3.Solver, policy: Policy, plant: Plant, safe: Formula,
               bad: Callable[[Fraction], z3.BoolRef], horizon: int,
               deadline: float, what: str) -> tuple[Status, np.ndarray | None, str] | None:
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
            return "unknown", None, (f"the {what} can violate in real arithmetic but not by "
                                     f"{float(MARGIN)}, and the candidate did not replay "
                                     "in float64")
        replay = _replay(policy, plant, safe, start, horizon)
        if replay is not None:
            return "unsafe", replay[0], replay[2] + " (replayed in float64)"
        candidate = True
    assert candidate
    return "unknown", None, (f"z3 found a violation of the {what} (by {float(MARGIN)}) "
                             "that does not replay in float64: the tanh enclosure or the "
                             "rounding bounds over-approximate")


def _as_float(v: z3.ExprRef) -> float:
    return float(Fraction(v.numerator_as_long(), v.denominator_as_long()))  # type: ignore


# ---------------------------------------------------------------- interval propagation

def _slope(t: Transform, a: float, b: float) -> tuple[float, float]:
    """Bounds on secant slopes of the transform between leaf values in [a, b]."""
    if t.kind == "identity":
        return 1.0, 1.0
    low, high = float(t.low), float(t.high)  # type: ignore[arg-type]
    if t.kind == "clip":
        if a > low and b < high:
            return 1.0, 1.0
        return (0.0, 0.0) if b < low or a > high else (0.0, 1.0)
    half = 0.5 * (high - low)
    near = 0.0 if a <= 0 <= b else min(abs(a), abs(b))
    far = max(abs(a), abs(b))
    return half * (1 - math.tanh(far) ** 2) * (1 - 1e-9), half * (1 - math.tanh(near) ** 2)


def _obs_box(plant: Plant, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A box containing the doubles observed from any state in [lo, hi]."""
    mid, rad = (lo + hi) / 2, (hi - lo) / 2
    o_mid = plant.C @ mid + plant.d
    o_rad = np.abs(plant.C) @ rad
    o_lo, o_hi = o_mid - o_rad, o_mid + o_rad
    o_err = _PAD * (np.abs(o_mid) + o_rad) + _U * np.maximum(np.abs(o_lo), np.abs(o_hi))
    return o_lo - o_err - _TINY, o_hi + o_err + _TINY


def _leaf_value_range(policy: Policy, o_lo: np.ndarray,
                      o_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on every output's float leaf value for inputs in [o_lo, o_hi] (padded well
    beyond the leaf rounding bound)."""
    R = regions(policy, _bounds(policy, o_lo, o_hi))
    zl, zh = np.maximum(R.lo, o_lo), np.minimum(R.hi, o_hi)  # (L, n)
    c_lo = np.where(R.coef > 0, R.coef * zl[:, None, :], R.coef * zh[:, None, :])
    c_hi = np.where(R.coef > 0, R.coef * zh[:, None, :], R.coef * zl[:, None, :])
    u_lo = (R.bias + c_lo.sum(axis=2)).min(axis=0)
    u_hi = (R.bias + c_hi.sum(axis=2)).max(axis=0)
    size = np.abs(R.bias).max(axis=0) + (np.abs(R.coef) * np.maximum(
        np.abs(zl), np.abs(zh))[:, None, :]).sum(axis=2).max(axis=0)
    pad = 1e-9 * size + 1e-300
    return u_lo - pad, u_hi + pad


def _bounds(policy: Policy, lo: np.ndarray, hi: np.ndarray) -> dict[str, tuple[float, float]]:
    return {inp.name: (float(a), float(b)) for inp, a, b in zip(policy.inputs, lo, hi,
                                                                strict=True)}


def _step_box(policy: Policy, plant: Plant, lo: np.ndarray,
              hi: np.ndarray) -> tuple[np.ndarray, np.ndarray] | str:
    """The box of successors of the box [lo, hi], or why it cannot be computed."""
    C, d = plant.C, plant.d
    o_lo, o_hi = _obs_box(plant, lo, hi)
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


def _leaf_successor(policy: Policy, plant: Plant, K: np.ndarray, b: np.ndarray,
                    zl: np.ndarray, zh: np.ndarray, xl: np.ndarray,
                    xh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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
        f_pad = 0.0 if out.transform.kind != "tanh_affine" else 2e-12 * (
            abs(out.transform.low) + abs(out.transform.high))  # type: ignore[arg-type]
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


def _box_safe(f: Formula, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Every point of the box satisfies ``f`` (sound; a disjunction must hold as one)."""
    if isinstance(f, Const):
        return f.value
    if isinstance(f, And):
        return all(_box_safe(a, lo, hi) for a in f.args)
    if isinstance(f, Or):
        return any(_box_safe(a, lo, hi) for a in f.args)
    assert isinstance(f, Compare)
    if f.op == "==":
        return all(lo[i] == hi[i] for (_, i), _ in f.lin.terms) and holds(
            f, {("x", i): Fraction(float(lo[i])) for i in range(len(lo))})
    worst = f.lin.const + sum((c * Fraction(float(hi[i] if c > 0 else lo[i]))
                               for (_, i), c in f.lin.terms), Fraction(0))
    return worst <= 0 if f.op == "<=" else worst < 0


def reach(policy: Policy, plant: Plant, init: tuple[np.ndarray, np.ndarray],
          horizon: int) -> tuple[list[tuple[np.ndarray, np.ndarray]], str | None]:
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


def intervals(policy: Policy, plant: Plant, init: tuple[np.ndarray, np.ndarray],
              safe: Formula, horizon: int) -> ClosedLoopResult:
    """Safety by interval propagation: "safe" is a proof; otherwise the corners and the
    centre of X0 are simulated, and a violating one is "unsafe" (replayed), else unknown."""
    start = time.perf_counter()
    method = "intervals: box propagation through leaf regions (sound but incomplete)"
    plant = plant.bind(policy)
    boxes, why = reach(policy, plant, init, horizon)
    for k, (lo, hi) in enumerate(boxes):
        if not _box_safe(safe, lo, hi):
            why = f"the box at step {k} is not inside the safe set"
            break
    else:
        if why is None:
            return ClosedLoopResult("safe", method, None, None, None,
                                    time.perf_counter() - start)
        k = len(boxes) - 1
    found = falsify(policy, plant, init, safe, horizon)
    if found is not None:
        return ClosedLoopResult("unsafe", method + "; counterexample by simulation", *found,
                                time.perf_counter() - start)
    return ClosedLoopResult("unknown", method, None, k, why, time.perf_counter() - start)


def falsify(policy: Policy, plant: Plant, init: tuple[np.ndarray, np.ndarray], safe: Formula,
            horizon: int, samples: int = 64,
            seed: int = 0) -> tuple[np.ndarray, int, str] | None:
    """A violating float64 trajectory from the centre, the corners (up to 256) or random
    points of X0 (plant bound), or None: cheap, and exact when it finds one."""
    lo, hi = (np.asarray(a, float) for a in init)
    corners = [np.where(np.array(bits, bool), hi, lo)
               for bits in itertools.islice(itertools.product((0, 1), repeat=plant.n), 256)]
    rng = np.random.default_rng(seed)
    for x0 in [(lo + hi) / 2, *corners, *rng.uniform(lo, hi, (samples, plant.n))]:
        replay = _replay(policy, plant, safe, np.clip(x0, lo, hi), horizon)
        if replay is not None:
            return replay[0], replay[1], replay[2] + " (simulated in float64)"
    return None


def check_closed_loop(policy: Policy, plant: Plant, init: tuple[np.ndarray, np.ndarray],
                      safe: Formula | str, horizon: int, *,
                      method: Literal["bmc", "intervals"] = "bmc",
                      timeout: float = 60.0) -> ClosedLoopResult:
    """``bmc`` (after a cheap simulation search for a counterexample) or ``intervals``,
    with the safe set given as text or a parsed formula."""
    f = parse_safe(plant, safe) if isinstance(safe, str) else safe
    if horizon < 0:
        raise PlantError("the horizon must be >= 0")
    if method == "intervals":
        return intervals(policy, plant, init, f, horizon)
    start = time.perf_counter()
    found = falsify(policy, plant.bind(policy), init, f, horizon)
    if found is not None:
        return ClosedLoopResult("unsafe", "simulation from X0 (before bmc), replayed with the "
                                "reference evaluator", *found, time.perf_counter() - start)
    return bmc(policy, plant, init, f, horizon, timeout=timeout)

