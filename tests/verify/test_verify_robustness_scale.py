"""``min_perturbation(..., scale="domain")``: each input measured as a fraction of its
declared domain width, cross-checked like the plain L∞ radius.

- Per leaf a cvxpy LP in scaled coordinates (z = (x − x0) / width): min t s.t. |z|∞ <= t,
  the leaf's float box, the leaf value past the threshold the test derives itself; the
  reported radius must match the best leaf to 1e-7.
- The witness replays (outside the range, its leaf, inside the domain, fixed inputs
  untouched), the radius is its exact weighted distance rounded up (rational arithmetic
  here), and no vertex of (the weighted ball whose radius is the double below r) ∩ (each
  leaf box) leaves the range: r is the smallest double at least the minimal distance.
- Cases found by search, each with what it exposed in the reference or the library.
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
    ConstantLeaf,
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
    continuous_policies,
    inside,
    leaf_float_boxes,
    region,
    vertices,
)
from tests.verify.test_verify_robustness import (
    feature_names,
    outside,
    per_leaf_reference,
    queries,
)
from verify.robustness import min_perturbation


def widths(policy: Policy) -> np.ndarray:
    return np.array([inp.high - inp.low for inp in policy.inputs])


def weighted_reference(
    policy: Policy, x0: np.ndarray, j: int, allowed: tuple, movable: np.ndarray
) -> tuple[float, float]:
    """(R_lo, R_hi) bracketing the smallest weighted L∞ distance: the per-leaf LPs of
    test_verify_robustness with |x_i − x0_i| <= t·width_i, in input coordinates (in
    coordinates relative to x0 the leaf sum at x0 far from a leaf is large, and its
    rounding would swamp the margin the bracket is for). Inputs of zero width stay fixed."""
    w = widths(policy)
    return per_leaf_reference(
        policy, x0, j, allowed, movable & (w > 0), "inf", width=np.where(w > 0, w, 1.0)
    )


def exact_weighted(a: np.ndarray, b: np.ndarray, w: np.ndarray, movable: np.ndarray) -> Fraction:
    return max(
        (
            abs(Fraction(float(u)) - Fraction(float(v))) / Fraction(float(s))
            for u, v, s, m in zip(a, b, w, movable, strict=True)
            if m and s > 0
        ),
        default=Fraction(0),
    )


def weighted_ball_inward(
    x0: np.ndarray, r: Fraction, w: np.ndarray, shrink: float
) -> tuple[np.ndarray, np.ndarray]:
    """The smallest and largest doubles within weighted distance r·(1 − shrink) of x0
    (exact rationals): coordinate i within R·w_i; x0 itself where r = 0."""
    lo, hi = np.empty_like(x0), np.empty_like(x0)
    R = r * (1 - Fraction(shrink))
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
    check_domain_scaled(policy, x0, j, allowed, movable)


def check_domain_scaled(
    policy: Policy, x0: np.ndarray, j: int, allowed: tuple, movable: np.ndarray
) -> None:
    res = min_perturbation(
        policy, x0, j, allowed, features=feature_names(policy, movable), scale="domain"
    )
    assert res.scale == "domain"
    w = widths(policy)
    r_lo, r_hi = weighted_reference(policy, x0, j, allowed, movable)
    x0_out = bool(outside(evaluate(policy, x0)[j : j + 1], allowed)[0])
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
    # The radius is the smallest double >= the exact minimal distance D, so D > the double
    # below the radius: nothing in that weighted ball leaves the range (vertices of each
    # leaf). Not the ball of the witness's distance d: the witness is the vertex at the
    # smallest double radius t that leaves, so d <= t, but D may be below d by up to one
    # ulp of t, which among subnormals is most of t (x0 = 5e-324, width 3: the witness
    # -1e-323 is 4.9e-324 away, -5e-324 leaves as well and is 3.3e-324 away; the radius
    # 5e-324 holds for both).
    b_lo, b_hi = weighted_ball_inward(x0, Fraction(math.nextafter(res.radius, 0.0)), w, 0.0)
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


def _tiny(terms: tuple[Term, ...]) -> Policy:
    """Subnormal bias, underflowing products: a leaf at x0 <= 1e-300 beside constants."""
    const = ConstantLeaf((-2.2e-311,))
    return Policy(
        "h",
        [Input("x0", low=0.0, high=0.5), Input("x1", low=-2.0, high=-2.0)],
        [Output("y0")],
        [Split(0, "<=", 1e-300, 1, 2), LinearLeaf((LinearOutput(-2.2e-311, terms),)), const],
    )


def _nearest_beside_zero() -> Policy:
    """x0 < -0.0 leads to a leaf far below the range; x0 = 5e-324 sits in a constant one."""
    const = ConstantLeaf((-2.2e-311,))
    low = LinearLeaf((LinearOutput(-2.2e-311, (Term(0, -4e-225), Term(1, 4e-225))),))
    return Policy(
        "h",
        [Input("x0", low=-1.0, high=2.0), Input("x1", low=-2.0, high=-2.0)],
        [Output("y0")],
        [Split(0, "<", -0.0, 1, 2), low, const],
    )


# Cases found by search (and the references' or the library's fault each one exposed):
SCALED_CASES = {
    # reference: its leaf sum at x0 (far from the leaf) rounded away the 3e-298 margin by
    # which the leaf leaves, and it called the point robust (the library's witness replays)
    "margin-below-rounding-at-x0": (
        _tiny((Term(0, 4e-225), Term(1, -5.7e-298))),
        [0.3524547719997062, -2.0],
        (None, 8.059768804334412e-298),
    ),
    # reference: a crossing in real arithmetic that the float64 sum never makes (4e-225·x
    # underflows for x <= 1e-300); the library's None is right
    "crossing-only-in-reals": (
        _tiny((Term(0, 4e-225),)),
        [0.31848084366072715, -2.0],
        (-2.2e-311, -2.2e-311),
    ),
    # test: the inward ball; the radius (5e-324) holds for the nearest witness, -5e-324,
    # 3.3e-324 away, and for -1e-323, 4.9e-324 away
    "subnormal-witnesses": (
        _nearest_beside_zero(),
        [5e-324, -2.0],
        (-2.4203288399140938e-225, -2.2e-311),
    ),
    # library: the weighted vertex stopped one double short of x + t·w (t·w rounded down,
    # then added rounded down), so the radius was one ulp too large
    "weighted-vertex-one-double-short": (
        Policy(
            "h",
            [Input("x0", low=-2.0, high=-2.0), Input("x1", low=-2.0, high=0.5)],
            [Output("y0")],
            [LinearLeaf((LinearOutput(-2.2e-311, (Term(0, 4e-225), Term(1, -1.0))),))],
        ),
        [-2.0, -1.9292008221363426],
        (0.2095243228221364, 2.429200822136343),
    ),
}


@pytest.mark.parametrize("case", SCALED_CASES)
def test_domain_scaled_cases_found_by_search(case: str) -> None:
    policy, x0, allowed = SCALED_CASES[case]
    check_domain_scaled(policy, np.array(x0), 0, allowed, np.ones(2, dtype=bool))


def test_domain_scaled_radius_is_the_smallest_double_over_the_distance() -> None:
    """The weighted-vertex case by hand: the radius is the witness's exact distance
    (x1 moves 1.7197… of a width of 2.5) rounded up, and the farthest double within the
    double below the radius does not leave the range."""
    policy, x0, allowed = SCALED_CASES["weighted-vertex-one-double-short"]
    res = min_perturbation(policy, x0, 0, allowed, scale="domain")
    assert res.witness is not None and res.radius is not None
    assert evaluate(policy, res.witness)[0] < allowed[0]
    d = (Fraction(res.witness[1]) - Fraction(x0[1])) / Fraction(2.5)
    below = Fraction(math.nextafter(res.radius, 0.0))
    assert Fraction(res.radius) >= d > below
    reach = Fraction(x0[1]) + below * Fraction(2.5)
    farthest = float(reach)
    if Fraction(farthest) > reach:
        farthest = math.nextafter(farthest, -math.inf)
    assert evaluate(policy, [-2.0, farthest])[0] >= allowed[0]


def two_inputs(high_b: float | None = 100.0) -> Policy:
    leaf = LinearLeaf((LinearOutput(0.0, (Term(0, 1.0), Term(1, 0.01))),))
    return Policy(
        "p",
        [Input("a", low=-1.0, high=1.0), Input("b", low=-100.0, high=high_b)],
        [Output("y")],
        [Split(0, "<=", 0.5, 1, 2), leaf, leaf],
    )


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
