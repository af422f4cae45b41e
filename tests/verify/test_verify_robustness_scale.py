"""``min_perturbation(..., scale="domain")``: each input measured as a fraction of its
declared domain width, cross-checked like the plain L∞ radius.

- Per leaf a cvxpy LP in scaled coordinates (z = (x − x0) / width): min t s.t. |z|∞ <= t,
  the leaf's float box, the leaf value past the threshold the test derives itself; the
  reported radius must match the best leaf to 1e-7.
- The witness replays (outside the range, its leaf, inside the domain, fixed inputs
  untouched), the radius is its exact weighted distance rounded up (rational arithmetic
  here), and no vertex of (the weighted ball of radius r·(1 − 1e-9)) ∩ (each leaf box)
  leaves the range.
- The command line: ``--scale domain`` gives the same radius, and refuses an unbounded
  input with one line and exit status 2.
"""

from __future__ import annotations

import json
import math
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from icct.cli import main
from icct.ir import (
    Input,
    LinearLeaf,
    LinearOutput,
    Output,
    Policy,
    Split,
    Term,
    dump,
    evaluate,
    leaf_index,
)
from tests.support.verify_helpers import (
    EPS,
    continuous_policies,
    crossing,
    inside,
    leaf_affine,
    leaf_float_boxes,
    linf_lp,
    region,
    vertices,
)
from tests.verify.test_verify_robustness import feature_names, outside, queries
from verify.robustness import min_perturbation


def widths(policy: Policy) -> np.ndarray:
    return np.array([inp.high - inp.low for inp in policy.inputs])


def weighted_reference(policy: Policy, x0: np.ndarray, j: int, allowed: tuple,
                       movable: np.ndarray) -> tuple[float, float]:
    """(R_lo, R_hi) bracketing the smallest weighted L∞ distance, one LP per leaf and side
    in the coordinates z = (x − x0) / width (bracket as in test_verify_robustness)."""
    w = widths(policy)
    movable = movable & (w > 0)
    fixed = ~movable
    transform = policy.outputs[j].transform
    r_lo = r_hi = math.inf
    for leaf, fb in leaf_float_boxes(policy).items():
        lo, hi = fb.lo.copy(), fb.hi.copy()
        if not ((lo[fixed] <= x0[fixed]) & (x0[fixed] <= hi[fixed])).all():
            continue
        lo[fixed] = hi[fixed] = x0[fixed]
        bias, coef = leaf_affine(policy, leaf, j)
        safe_w = np.where(w > 0, w, 1.0)
        z_lo, z_hi = (lo - x0) / safe_w, (hi - x0) / safe_w
        z_lo[fixed] = z_hi[fixed] = 0.0
        for bound, above in ((allowed[1], True), (allowed[0], False)):
            if bound is None:
                continue
            cr = crossing(transform, bound, above)
            if cr is None:
                continue
            sign = 1.0 if above else -1.0
            c = np.where(movable, sign * coef, 0.0)
            rest = sign * (bias + float(coef @ x0))  # the value at z = 0 (x = x0)
            delta = 4 * EPS * (abs(bias) + float(np.abs(coef) @ np.maximum(abs(lo), abs(hi))))
            cz = c * w  # the leaf value per unit of z
            if not (cz != 0).any():
                y = evaluate(policy, np.clip(x0, lo, hi))[j:j + 1]
                if outside(y, (None, bound) if above else (bound, None))[0]:
                    d = float(np.max(np.maximum(np.maximum(z_lo, -z_hi), 0.0), initial=0.0))
                    r_lo, r_hi = min(r_lo, d), min(r_hi, d)
                continue
            zeros = np.zeros_like(x0)
            r_lo = min(r_lo, linf_lp(zeros, z_lo, z_hi, cz, cr[0] - rest - delta))
            r_hi = min(r_hi, linf_lp(zeros, z_lo, z_hi, cz, cr[1] - rest + delta))
    return r_lo, r_hi


def exact_weighted(a: np.ndarray, b: np.ndarray, w: np.ndarray, movable: np.ndarray) -> Fraction:
    return max((abs(Fraction(float(u)) - Fraction(float(v))) / Fraction(float(s))
                for u, v, s, m in zip(a, b, w, movable, strict=True) if m and s > 0),
               default=Fraction(0))


def weighted_ball_inward(x0: np.ndarray, r: float, w: np.ndarray,
                         shrink: float) -> tuple[np.ndarray, np.ndarray]:
    """The smallest and largest doubles within weighted distance r·(1 − shrink) of x0
    (exact rationals): coordinate i within R·w_i."""
    lo, hi = np.empty_like(x0), np.empty_like(x0)
    R = Fraction(r) * (1 - Fraction(shrink))
    for i, (v, s) in enumerate(zip(x0.tolist(), w.tolist(), strict=True)):
        top, bottom = Fraction(v) + R * Fraction(s), Fraction(v) - R * Fraction(s)
        up, down = float(top), float(bottom)
        if Fraction(up) > top:
            up = math.nextafter(up, -math.inf)
        if Fraction(down) < bottom:
            down = math.nextafter(down, math.inf)
        lo[i], hi[i] = down, up
    return lo, hi


@settings(max_examples=60, deadline=None)
@given(st.data(), st.integers(0, 2**32 - 1))
def test_domain_scaled_radius_equals_lp_and_is_exact(data: st.DataObject, seed: int) -> None:
    policy = data.draw(continuous_policies(max_depth=4, max_inputs=4, bounded=True))
    x0, j, allowed, movable = data.draw(queries(policy, seed))
    res = min_perturbation(policy, x0, j, allowed, features=feature_names(policy, movable),
                           scale="domain")
    assert res.scale == "domain"
    w = widths(policy)
    r_lo, r_hi = weighted_reference(policy, x0, j, allowed, movable)
    x0_out = bool(outside(evaluate(policy, x0)[j:j + 1], allowed)[0])
    if res.radius is None:
        assert r_hi == math.inf and not x0_out
        return
    if x0_out:
        assert res.radius == 0.0
        return
    tol = 1e-7 * (1 + r_lo)
    assert r_lo - tol <= res.radius <= r_hi + tol, (res.radius, r_lo, r_hi)
    wit = np.array(res.witness)
    lo, hi = region(policy)  # type: ignore[misc]
    assert inside(wit[None], lo, hi)[0] and leaf_index(policy, wit) == res.leaf
    assert (wit[~movable] == x0[~movable]).all()
    assert outside(np.array([float(evaluate(policy, wit)[j])]), allowed)[0]
    d = exact_weighted(wit, x0, w, movable)
    assert Fraction(res.radius) >= d and Fraction(res.radius) - d <= Fraction(math.ulp(res.radius))
    # nothing in the weighted ball shrunk by 1e-9 leaves the range (vertices of each leaf)
    b_lo, b_hi = weighted_ball_inward(x0, res.radius, w, 1e-9)
    b_lo = np.where(movable, b_lo, x0)
    b_hi = np.where(movable, b_hi, x0)
    parts = []
    for fb in leaf_float_boxes(policy).values():
        a, b = np.maximum(fb.lo, b_lo), np.minimum(fb.hi, b_hi)
        if (a <= b).all():
            parts.append(vertices(a, b))
    if parts:
        V = np.concatenate(parts)
        assert not outside(evaluate(policy, V)[:, j], allowed).any()


def two_inputs(high_b: float | None = 100.0) -> Policy:
    leaf = LinearLeaf((LinearOutput(0.0, (Term(0, 1.0), Term(1, 0.01))),))
    return Policy("p", [Input("a", low=-1.0, high=1.0), Input("b", low=-100.0, high=high_b)],
                  [Output("y")], [Split(0, "<=", 0.5, 1, 2), leaf, leaf])


def test_domain_scale_treats_inputs_alike() -> None:
    """y = a + 0.01 b: in units, moving b by 1 moves y as much as moving a by 0.01; as
    fractions of the domains (widths 2 and 200) the two are worth the same."""
    p = two_inputs()
    units = min_perturbation(p, [0.0, 0.0], "y", (None, 1.0))
    scaled = min_perturbation(p, [0.0, 0.0], "y", (None, 1.0), scale="domain")
    # units: a + 0.01 b reaches 1 at t + 0.01 t = 1; fractions: 2t + 2t = 1
    assert abs(units.radius - 1 / 1.01) < 1e-12 and abs(scaled.radius - 0.25) < 1e-12


def test_cli_scale_domain(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "p.json"
    dump(two_inputs(), path)
    args = ["robustness", str(path), "--point", "a=0,b=0", "--allowed", "y=:1"]
    assert main([*args, "--scale", "domain", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["scale"] == "domain" and abs(doc["radius"] - 0.25) < 1e-12
    assert main([*args, "--scale", "domain"]) == 0
    assert "fractions of each input's declared domain width" in capsys.readouterr().out
    dump(two_inputs(high_b=None), path)
    assert main([*args, "--scale", "domain"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("icct: error: ") and err.count("\n") == 1 and "'b'" in err
    assert main([*args, "--scale", "domain", "--features", "a"]) == 0  # b does not move
