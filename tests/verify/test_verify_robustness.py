"""``verify.min_perturbation`` cross-checked by independent methods.

- L∞: per leaf a cvxpy LP (min t s.t. |x − x0|∞ <= t, x in the leaf's float box, leaf value
  past the leaf-value threshold the test derives itself from the transform, fixed
  features at x0), minimized over leaves; the reported radius must match it to 1e-7.
- Every witness is replayed on the reference evaluator (outside the allowed range, its
  leaf, inside the domain, fixed features untouched, its distance is the radius), and
  minimality is sampled: every vertex of (L∞ ball of radius r·(1 − 1e-9)) ∩ (each leaf's
  float box), plus random points of the ball, stays inside the allowed range. Within a leaf
  the float output is monotone in each input, so those vertices are where it is extreme.
- radius None is compared with the same vertices over the whole domain and with
  ``output_range``.
- L1 / L2: an exact fractional-knapsack greedy (L1) and the KKT projection (L2) per leaf,
  the norm inequality against the exact L∞ radius, and the same replay.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from icct.ir import (
    CategoricalLeaf,
    ConstantLeaf,
    Input,
    IRError,
    LinearLeaf,
    LinearOutput,
    Output,
    Policy,
    Split,
    Term,
    Transform,
    evaluate,
    leaf_index,
)
from tests.support.strategies import probes
from tests.support.verify_helpers import (
    DBL_MAX,
    EPS,
    ball_inward,
    box_distance,
    continuous_policies,
    crossing,
    distance,
    exact_distance,
    inside,
    l1_greedy,
    l2_projection,
    leaf_affine,
    leaf_float_boxes,
    linf_lp,
    region,
    sub_boxes,
    uniform_in,
    vertices,
)
from verify.ranges import output_range
from verify.robustness import min_perturbation, min_perturbation_batch

Allowed = tuple[float | None, float | None]
TINY = 5e-324  # the smallest subnormal double


def outside(y: np.ndarray, allowed: Allowed) -> np.ndarray:
    a, b = allowed
    out = np.isnan(y)
    if a is not None:
        out |= y < a
    if b is not None:
        out |= y > b
    return out


# ---------------------------------------------------------------------------------------
# Queries


KINDS = ("both",) * 4 + ("upper", "lower", "outside", "none")


@st.composite
def queries(
    draw: st.DrawFn,
    policy: Policy,
    seed: int,
    kinds: tuple[str, ...] = KINDS,
    restrict: bool = True,
) -> tuple[np.ndarray, int, Allowed, np.ndarray]:
    """x0 (in the domain; often on a threshold or next to it), an output, an allowed
    range around (sometimes not around) the output at x0, and which inputs may move.

    The ends are placed between the output at x0 and the output's extremes over the
    leaf-box vertices (found by evaluating them, not by verify), so that most ranges can
    be left, some only far away, some not at all."""
    X = probes(policy, seed, count=10)
    lo, hi = region(policy)  # type: ignore[misc]
    X = X[inside(X, lo, hi)]
    x0 = X[draw(st.integers(0, len(X) - 1))]
    j = draw(st.integers(0, len(policy.outputs) - 1))
    y0 = float(evaluate(policy, x0)[j])
    V = np.concatenate([vertices(fb.lo, fb.hi) for fb in leaf_float_boxes(policy).values()])
    Y = evaluate(policy, V)[:, j]
    Y = Y[np.isfinite(Y)]
    y_lo, y_hi = float(Y.min(initial=y0)), float(Y.max(initial=y0))  # Y may be empty (all inf)

    rng = np.random.default_rng(seed)  # spread evenly (hypothesis favours 0 and the ends)

    def end(extreme: float, side: float) -> float:
        if draw(st.integers(0, 4)) == 0:  # a plain margin, regardless of the extremes
            return y0 + side * draw(st.sampled_from([0.0, 0.5, float(rng.uniform(0, 3))]))
        return y0 + side * float(rng.uniform(0.02, 1.1)) * abs(extreme - y0)

    kind = draw(st.sampled_from(kinds))
    a: float | None = end(y_lo, -1.0)
    b: float | None = end(y_hi, 1.0)
    if kind == "upper":
        a = None
    elif kind == "lower":
        b = None
    elif kind == "outside":  # x0 itself is above the range
        b = y0 - draw(st.floats(1e-3, 1))
        a = b - draw(st.floats(0, 3))
    elif kind == "none":
        a = b = None
    movable = np.ones(len(policy.inputs), dtype=bool)
    if restrict and draw(st.booleans()):
        movable = np.array(
            draw(st.lists(st.booleans(), min_size=len(movable), max_size=len(movable)))
        )
    return x0, j, (a, b), movable


def feature_names(policy: Policy, movable: np.ndarray) -> list[str] | None:
    if movable.all():
        return None
    return [name for name, m in zip(policy.input_names, movable, strict=True) if m]


# ---------------------------------------------------------------------------------------
# Independent per-leaf answers


def per_leaf_reference(
    policy: Policy,
    x0: np.ndarray,
    j: int,
    allowed: Allowed,
    movable: np.ndarray,
    norm: str,
    box: dict | None = None,
    width: np.ndarray | None = None,
) -> tuple[float, float]:
    """(R_lo, R_hi) bracketing the smallest ``norm`` distance from x0 to a double of
    box ∩ domain (fixed inputs at x0) whose deployed output j leaves ``allowed``; for L∞
    optionally weighted, max |x_i − x0_i| / width_i (width > 0).

    Per leaf and side: where the leaf value is constant over the part of the leaf the
    movable inputs reach, the reference evaluator decides and the answer is the distance to
    the leaf box; otherwise the smallest distance at which the leaf value reaches the
    threshold from ``crossing`` (LP for L∞, greedy for L1, projection for L2), once at the
    lower end of its bracket (R_lo) and once at the upper end (R_hi). The brackets also
    absorb the rounding of the float64 leaf sum (4 eps of its terms' magnitude, and one
    smallest subnormal per product, which may underflow). For
    identity and clip outputs the bracket is one ulp wide; for tanh_affine it widens only
    near the saturation of tanh."""
    assert width is None or norm == "inf"
    solve = {"inf": functools.partial(linf_lp, width=width), "1": l1_greedy, "2": l2_projection}[
        norm
    ]
    order = {"inf": np.inf, "1": 1, "2": 2}[norm]
    transform = policy.outputs[j].transform
    fixed = ~movable
    r_lo = r_hi = math.inf
    for leaf, fb in leaf_float_boxes(policy, box).items():
        lo, hi = fb.lo.copy(), fb.hi.copy()
        if not ((lo[fixed] <= x0[fixed]) & (x0[fixed] <= hi[fixed])).all():
            continue
        lo[fixed] = hi[fixed] = x0[fixed]
        bias, coef = leaf_affine(policy, leaf, j)
        for bound, above in ((allowed[1], True), (allowed[0], False)):
            if bound is None:
                continue
            cr = crossing(transform, bound, above)
            if cr is None:
                continue
            sign = 1.0 if above else -1.0
            c = np.where(movable, sign * coef, 0.0)
            if not (c != 0).any():
                y = evaluate(policy, np.clip(x0, lo, hi))[j : j + 1]
                if outside(y, (None, bound) if above else (bound, None))[0]:
                    d = box_distance(x0, lo, hi, order, width)
                    r_lo, r_hi = min(r_lo, d), min(r_hi, d)
                continue
            rest = sign * (bias + float(np.where(fixed, coef * x0, 0.0).sum()))
            reach = np.abs(c) * np.maximum(abs(lo), abs(hi))
            # each product that underflows is off by up to half the smallest subnormal,
            # whatever its relative error
            delta = (
                4 * EPS * (abs(bias) + float(np.abs(coef) @ np.maximum(abs(lo), abs(hi))))
                + len(c) * TINY
            )
            # Coefficients negligible next to the largest (1e-162 beside 1.1) make an LP
            # badly scaled: drop them and widen the bracket by all they can contribute.
            tiny = np.abs(c) < 1e-9 * np.abs(c).max()
            delta += float(reach[tiny].sum())
            c = np.where(tiny, 0.0, c)
            v_lo, v_hi = cr[0] - rest - delta, cr[1] - rest + delta
            top = float(c @ np.where(c > 0, hi, lo))  # the leaf's largest value (real)
            if top < v_lo - 1e-9 * (1 + abs(v_lo)):
                continue  # clearly out of reach: no solver call needed
            r_lo = min(r_lo, solve(x0, lo, hi, c, v_lo))
            r_hi = min(r_hi, solve(x0, lo, hi, c, v_hi))
    return r_lo, r_hi


def assert_matches_reference(radius: float | None, ref: tuple[float, float], rel: float) -> None:
    r_lo, r_hi = ref
    if radius is None:
        assert r_hi == math.inf, f"radius None, but a leaf surely leaves at {r_hi}"
        return
    assert r_lo < math.inf, f"radius {radius}, but no leaf can leave the range"
    tol = rel * (1 + r_lo)
    assert r_lo - tol <= radius <= r_hi + tol, (radius, ref)


# ---------------------------------------------------------------------------------------
# Replay and sampled minimality


def check_result(
    policy: Policy,
    x0: np.ndarray,
    j: int,
    allowed: Allowed,
    movable: np.ndarray,
    res: object,
    seed: int,
    box: dict | None = None,
    norm: str = "inf",
) -> None:
    reg = region(policy, box)
    assert reg is not None
    assert res.norm == norm  # type: ignore[attr-defined]
    radius, witness = res.radius, res.witness  # type: ignore[attr-defined]
    x0_out = bool(outside(evaluate(policy, x0)[j : j + 1], allowed)[0])
    if x0_out and inside(x0[None], *reg)[0]:
        assert radius == 0.0 and witness == tuple(x0.tolist()), res
    if radius is None:
        assert witness is None and res.leaf is None and res.value is None  # type: ignore[attr-defined]
        check_nothing_leaves(policy, x0, j, allowed, movable, math.inf, seed, box)
        # output_range over the reachable region (box ∩ domain, fixed inputs at x0) agrees.
        reach = dict(box or {})
        for name, v, m in zip(policy.input_names, x0.tolist(), movable, strict=True):
            if not m:
                lo, hi = reach.get(name, (None, None))
                if (lo is not None and v < lo) or (hi is not None and v > hi):
                    return  # x0 is outside the box on a fixed input: nothing is reachable
                reach[name] = (v, v)
        if region(policy, reach) is not None:
            r = output_range(policy, reach)[j]
            ends = np.array([r.min.value, r.max.value])
            assert not outside(ends, allowed).any(), "output_range says the range is left"
        return
    w = np.array(witness)
    assert inside(w[None], *reg)[0], "witness outside the domain"
    assert (w[~movable] == x0[~movable]).all(), "a fixed feature moved"
    y = float(evaluate(policy, w)[j])
    assert (math.isnan(y) and math.isnan(res.value)) or y == res.value  # type: ignore[attr-defined]
    assert outside(np.array([y]), allowed)[0], "witness does not leave the range"
    assert leaf_index(policy, w) == res.leaf  # type: ignore[attr-defined]
    if norm == "inf":
        d = exact_distance(w, x0)
        assert Fraction(radius) >= d, "radius understates the witness distance"
        assert Fraction(radius) - d <= Fraction(math.ulp(radius)), (radius, float(d))
        check_nothing_leaves(policy, x0, j, allowed, movable, radius, seed, box)
    else:
        d = distance(w, x0, 1 if norm == "1" else 2)
        assert abs(d - radius) <= 1e-12 * d, f"radius {radius!r}, witness distance {d!r}"


def check_nothing_leaves(
    policy: Policy,
    x0: np.ndarray,
    j: int,
    allowed: Allowed,
    movable: np.ndarray,
    r: float,
    seed: int,
    box: dict | None = None,
) -> None:
    """No double of box ∩ domain within L∞ distance r·(1 − 1e-9) of x0 (fixed inputs at x0)
    leaves ``allowed``: checked on every vertex of the ball ∩ each leaf's float box, and on
    random points of the ball ∩ domain. (r = 0: there is nothing strictly closer.)"""
    if r <= 0:
        return
    rng = np.random.default_rng(seed)
    reg_lo, reg_hi = region(policy, box)  # type: ignore[misc]
    if r == math.inf:
        b_lo, b_hi = np.full_like(x0, -DBL_MAX), np.full_like(x0, DBL_MAX)
    else:
        b_lo, b_hi = ball_inward(x0, r, shrink=1e-9)
    b_lo = np.where(movable, b_lo, x0)
    b_hi = np.where(movable, b_hi, x0)
    parts = []
    for fb in leaf_float_boxes(policy, box).values():
        lo, hi = np.maximum(fb.lo, b_lo), np.minimum(fb.hi, b_hi)
        if (lo <= hi).all():
            parts.append(vertices(lo, hi))
    lo, hi = np.maximum(reg_lo, b_lo), np.minimum(reg_hi, b_hi)
    if (lo <= hi).all():
        parts.append(uniform_in(lo, hi, rng, 200))
    if not parts:
        return
    X = np.concatenate(parts)
    bad = outside(evaluate(policy, X)[:, j], allowed)
    assert not bad.any(), f"{X[bad][0]} leaves {allowed} within {r} of {x0}"


def nan_reachable(policy: Policy, j: int, box: dict | None = None) -> bool:
    """Whether output j is NaN (inf − inf) at some double of box ∩ domain; if anywhere, then
    at a vertex of a leaf box (see test_verify_ranges)."""
    V = [vertices(fb.lo, fb.hi) for fb in leaf_float_boxes(policy, box).values()]
    return bool(np.isnan(evaluate(policy, np.concatenate(V))[:, j]).any())


def perturb(policy: Policy, j: int, box: dict | None, call: Callable[[], object]) -> object:
    """``call()``, which may refuse with IRError only where NaN is reachable (then no radius
    is right without the distance to the NaN set); None when it refused."""
    if nan_reachable(policy, j, box):
        try:
            return call()
        except IRError:
            return None
    return call()


# ---------------------------------------------------------------------------------------
# L∞


@settings(max_examples=80, deadline=None)
@given(st.data(), st.integers(0, 2**32 - 1))
def test_linf_radius_equals_lp_per_leaf(data: st.DataObject, seed: int) -> None:
    policy = data.draw(continuous_policies(max_depth=4, max_inputs=5, bounded=True))
    for _ in range(2):
        x0, j, allowed, movable = data.draw(queries(policy, seed))
        res = min_perturbation(
            policy, x0, policy.outputs[j].name, allowed, features=feature_names(policy, movable)
        )
        assert_matches_reference(
            res.radius, per_leaf_reference(policy, x0, j, allowed, movable, "inf"), rel=1e-7
        )
        check_result(policy, x0, j, allowed, movable, res, seed)


@settings(max_examples=120, deadline=None)
@given(st.data(), st.integers(0, 2**32 - 1))
def test_linf_witness_replays_and_nothing_closer_leaves(data: st.DataObject, seed: int) -> None:
    """Also on domains with unbounded sides, 1-6 inputs, and with a narrowed domain."""
    policy = data.draw(continuous_policies())
    box = data.draw(sub_boxes(policy)) if data.draw(st.booleans()) else None
    x0, j, allowed, movable = data.draw(queries(policy, seed))
    if region(policy, box) is None:
        with pytest.raises(IRError):
            min_perturbation(policy, x0, j, allowed, domain=box)
        return
    res = perturb(
        policy,
        j,
        box,
        lambda: min_perturbation(
            policy, x0, j, allowed, features=feature_names(policy, movable), domain=box
        ),
    )
    if res is not None:
        check_result(policy, x0, j, allowed, movable, res, seed, box)


def test_a_leaf_beyond_the_range_on_one_side_is_found_from_the_other_side() -> None:
    """Found by hypothesis (test_batch_equals_one_point_at_a_time): with only x4 movable and
    x4 on the threshold, the one leaf outside [0, 0] (y = x0 + x1 = -2.38, below it) is
    reached one double above -2. The search for crossings above the range took in every
    leaf it could not reach (inf <= inf) and reported the point itself."""
    zero = LinearLeaf((LinearOutput(0.0, ()),))
    sum01 = LinearLeaf((LinearOutput(0.0, (Term(0, 1.0), Term(1, 1.0))),))
    policy = Policy(
        "one_leaf_below",
        tuple(Input(f"x{i}", "m", None, None, "state") for i in range(5)),
        (Output("y0", "N", Transform("identity")),),
        actions=None,
        nodes=(
            Split(4, "<=", -2.0, 1, 2),  # x4 <= -2: zero
            zero,
            Split(0, "<=", -2.0, 3, 4),  # x4 > -2 and x0 <= -2: x0 + x1
            sum01,
            zero,
        ),
    )
    x = np.array([-2.870027544791747, 0.49120614040178356, 3.85554154501365, -1.44, -2.0])
    want = math.nextafter(-2.0, math.inf)
    for got in (
        min_perturbation(policy, x, "y0", (0.0, 0.0), features=["x4"]),
        *min_perturbation_batch(policy, x[None], "y0", (0.0, 0.0), features=["x4"]),
    ):
        assert got.radius == want - -2.0 and got.leaf == 3
        assert got.witness == (*x[:4].tolist(), want)
        assert evaluate(policy, np.array(got.witness))[0] == x[0] + x[1]


@settings(max_examples=50, deadline=None)
@given(st.data(), st.integers(0, 2**32 - 1))
def test_batch_equals_one_point_at_a_time(data: st.DataObject, seed: int) -> None:
    policy = data.draw(continuous_policies(max_depth=4))
    box = data.draw(sub_boxes(policy)) if data.draw(st.booleans()) else None
    if region(policy, box) is None:
        return
    x0, j, allowed, movable = data.draw(queries(policy, seed))
    rng = np.random.default_rng(seed)
    X = probes(policy, seed, count=15)
    X = np.concatenate([X[rng.permutation(len(X))[:20]], x0[None], x0[None]])
    features = feature_names(policy, movable)
    batch = perturb(
        policy,
        j,
        box,
        lambda: min_perturbation_batch(policy, X, j, allowed, features=features, domain=box),
    )
    if batch is None:  # refused (NaN reachable): so must every single point be
        with pytest.raises(IRError):
            min_perturbation(policy, x0, j, allowed, features=features, domain=box)
        return
    assert len(batch) == len(X)  # type: ignore[arg-type]
    for x, got in zip(X, batch, strict=True):  # type: ignore[call-overload]
        one = min_perturbation(policy, x, j, allowed, features=features, domain=box)
        assert (got.radius, got.witness, got.leaf, got.norm, got.method) == (
            one.radius,
            one.witness,
            one.leaf,
            one.norm,
            one.method,
        )
        assert (
            (got.value is None and one.value is None)
            or got.value == one.value
            or (math.isnan(got.value) and math.isnan(one.value))
        )


# ---------------------------------------------------------------------------------------
# L1 and L2


@pytest.mark.parametrize("norm", ["1", "2"])
@settings(max_examples=20, deadline=None)
@given(data=st.data(), seed=st.integers(0, 2**32 - 1))
def test_l1_l2_radius_equals_exact_per_leaf_and_bounds_linf(
    norm: str, data: st.DataObject, seed: int
) -> None:
    """cvxpy's answer is accurate to its tolerance, so the exact per-leaf answers (greedy
    for L1, KKT projection for L2) are matched to 1e-6. The L∞ radius is exact and
    ‖v‖₁ >= ‖v‖₂ >= ‖v‖∞, so neither radius may be smaller than it."""
    policy = data.draw(continuous_policies(max_depth=3, max_inputs=3, bounded=True))
    x0, j, allowed, movable = data.draw(
        queries(
            policy,
            seed,
            kinds=("both", "both", "upper", "lower"),
            restrict=data.draw(st.integers(0, 3)) == 0,
        )
    )
    # Mostly questions where a linear leaf whose output varies has to be solved for (cvxpy
    # is slow: spend it where it matters).
    V = np.concatenate([vertices(fb.lo, fb.hi) for fb in leaf_float_boxes(policy).values()])
    Y = evaluate(policy, V)[:, j]
    linear = [
        k
        for k in leaf_float_boxes(policy)
        if isinstance(policy.nodes[k], LinearLeaf) and (leaf_affine(policy, k, j)[1] != 0).any()
    ]
    assume((linear and Y.max() > Y.min()) or data.draw(st.integers(0, 4)) == 0)
    features = feature_names(policy, movable)
    res = min_perturbation(policy, x0, j, allowed, norm=norm, features=features)  # type: ignore[arg-type]
    assert_matches_reference(
        res.radius, per_leaf_reference(policy, x0, j, allowed, movable, norm), rel=1e-6
    )
    check_result(policy, x0, j, allowed, movable, res, seed, norm=norm)
    check_certified(res, per_leaf_reference(policy, x0, j, allowed, movable, norm))
    linf = min_perturbation(policy, x0, j, allowed, features=features)
    assert (res.radius is None) == (linf.radius is None)
    if res.radius is not None:
        assert res.radius >= linf.radius * (1 - 1e-9)


def check_certified(res: object, ref: tuple[float, float]) -> None:
    """An L1/L2 answer carries its lower bound: below the reference's upper end (it is a
    bound), within 1e-7 of the radius unless the method says it is not, and so wherever
    the reference itself is that sure (its bracket is as wide as the leaf sum's rounding:
    radii of a few ulps of the inputs cannot be certified by either)."""
    radius, lower = res.radius, res.lower  # type: ignore[attr-defined]
    if radius is None or radius == 0.0:
        return
    assert lower is not None and lower <= radius
    assert lower <= ref[1] * (1 + 1e-6) + 1e-12, (lower, ref)
    certified = "NOT certified" not in res.method  # type: ignore[attr-defined]
    assert certified == (radius - lower <= 1e-7 * radius), res
    if math.isfinite(ref[1]) and ref[1] - ref[0] <= 1e-9 * ref[1]:
        assert certified, f"the solvers could not certify {res} (reference {ref})"


def fixed_input_dwarfs_movable() -> Policy:
    """y0 = 2.2e-36·x0 + 2.6e-275·x2 + x1 in (-2, -0.5], zero elsewhere; x1's domain is
    the single value 0."""
    zero = LinearLeaf((LinearOutput(0.0, ()), LinearOutput(0.0, ())))
    linear = LinearLeaf(
        (
            LinearOutput(
                0.0,
                (Term(0, 2.186857759880622e-36), Term(2, 2.6248017634336914e-275), Term(1, 1.0)),
            ),
            LinearOutput(0.0, (Term(0, 1.0),)),
        )
    )
    return Policy(
        "p",
        [
            Input("x0", low=-3.0, high=0.0),
            Input("x1", low=0.0, high=0.0),
            Input("x2", low=-3.0, high=0.0),
        ],
        [Output("y0"), Output("y1")],
        [Split(0, "<=", -0.5, 1, 4), Split(0, "<=", -2.0, 2, 3), zero, linear, zero],
    )


@pytest.mark.parametrize("norm", ["1", "2"])
def test_l1_l2_fixed_inputs_are_constants_not_constraints(norm: str) -> None:
    """Only x0 moves. As an equality constraint inside the program, x1's coefficient (1.0,
    4.6e35 times x0's once scaled) wrecked the solver's tolerances, no point came back, and
    the extreme vertex x0 = -0.5 was reported (0.589). The nearest leaving point is where
    2.2e-36·x0 falls below the range's low end -1.64e-36: x0 = -0.74999…, 0.3391 away (as
    the exact per-leaf answer and the L∞ radius, in one dimension)."""
    p = fixed_input_dwarfs_movable()
    x0 = np.array([-1.089114938035637, 0.0, -1.2854105078107172])
    allowed = (-3.7918964060389086e-36, -1.6401380715123017e-36)
    movable = np.array([True, False, False])
    res = min_perturbation(p, x0, 0, allowed, norm=norm, features=["x0"])  # type: ignore[arg-type]
    ref = per_leaf_reference(p, x0, 0, allowed, movable, norm)
    assert_matches_reference(res.radius, ref, rel=1e-6)
    assert abs(res.radius - 0.33911733800799) < 1e-9
    check_result(p, x0, 0, allowed, movable, res, 0, norm=norm)
    check_certified(res, ref)
    linf = min_perturbation(p, x0, 0, allowed, features=["x0"])
    assert abs(res.radius - linf.radius) <= 1e-7 * linf.radius


def rounded_crossing() -> Policy:
    """Leaf 2: y = a + 0.001·b − c, summed left to right: with a = c = 1e10 fixed, the
    float sum moves in steps of 2**-19 (cancellation), so it exceeds 2e-6 only at
    b = 0.00286…, though the real sum does at b = 0.002. Leaf 1 (b <= -0.0025): y = 10."""
    leaf = LinearLeaf((LinearOutput(0.0, (Term(0, 1.0), Term(1, 1e-3), Term(2, -1.0))),))
    return Policy(
        "p",
        [Input("a"), Input("b", low=-1.0, high=1.0), Input("c")],
        [Output("y")],
        [Split(1, "<=", -2.5e-3, 1, 2), ConstantLeaf((10.0,)), leaf],
    )


@pytest.mark.parametrize("scale", ["units", {"a": 1.0, "b": 2.0, "c": 1.0}])
def test_linf_a_leaf_nearer_than_a_rounded_crossing_is_found(scale: object) -> None:
    """The candidates were the leaves whose real crossing t* is within 1e-9 of the best
    (0.002, leaf 2), but leaf 2's float crossing is at 0.00286: leaf 1, 0.0025 away, was
    never tried, and 0.00286 was reported as minimal."""
    p = rounded_crossing()
    x0 = np.array([1e10, 0.0, 1e10])
    assert evaluate(p, [1e10, 0.002, 1e10])[0] <= 2e-6 < evaluate(p, [1e10, 0.0029, 1e10])[0]
    unit = 1.0 if scale == "units" else 2.0
    res = min_perturbation(p, x0, "y", (None, 2e-6), features=["b"], scale=scale)  # type: ignore[arg-type]
    assert res.leaf == 1 and res.witness == (1e10, -2.5e-3, 1e10)
    assert res.radius == 2.5e-3 / unit
    movable = np.array([False, True, False])
    batch = min_perturbation_batch(
        p, np.array([x0, x0]), "y", (None, 2e-6), features=["b"], scale=scale
    )  # type: ignore[arg-type]
    assert [r.radius for r in batch] == [res.radius] * 2
    if scale == "units":
        check_result(p, x0, 0, (None, 2e-6), movable, res, 0)
        assert_matches_reference(
            res.radius, per_leaf_reference(p, x0, 0, (None, 2e-6), movable, "inf"), rel=1e-7
        )


def test_linf_radius_near_dbl_max_is_exact_without_overflow() -> None:
    """t*·(1 + 2**-46) overflows for t* within 2**-46 of DBL_MAX: the bracket's top is
    then the saturation radius, as unrounded, with no warning, and the answer is exact."""
    p = Policy(
        "p", [Input("a")], [Output("y")], [LinearLeaf((LinearOutput(0.0, (Term(0, 1.0),)),))]
    )
    x0, b = -DBL_MAX / 2, DBL_MAX / 2 * (1 - 2**-50)
    with warnings.catch_warnings():  # (x0 − DBL_MAX, the distance to the far end, does
        # overflow, harmlessly and silently: that end is on the other side)
        warnings.simplefilter("error", RuntimeWarning)
        res = min_perturbation(p, [x0], "y", (None, b))
    assert res.witness is not None and res.witness[0] > b
    # the nearest leaving input is the double above b; the radius is the smallest double
    # at least its distance (the witness may be a double further: radii are 2**971 apart)
    d = Fraction(math.nextafter(b, math.inf)) - Fraction(x0)
    assert Fraction(res.radius) >= d > Fraction(math.nextafter(res.radius, 0.0))
    assert Fraction(res.radius) >= Fraction(res.witness[0]) - Fraction(x0)


# ---------------------------------------------------------------------------------------
# Edge cases


def ramp() -> Policy:
    """y = x0 + 10·x1 on [-2, 2]², split at x0 <= 0.5 into two copies."""
    leaf = LinearLeaf((LinearOutput(0.0, (Term(0, 1.0), Term(1, 10.0))),))
    return Policy(
        "ramp",
        [Input("a", low=-2.0, high=2.0), Input("b", low=-2.0, high=2.0)],
        [Output("y")],
        [Split(0, "<=", 0.5, 1, 2), leaf, leaf],
    )


def test_closed_form_example() -> None:
    """From (0, 0) with y <= 1.05 allowed: y = a + 10b first exceeds 1.05 at radius
    1.05/11 (moving both), but only b may move → 0.105; only a may move → 1.05."""
    p = ramp()
    both = min_perturbation(p, [0.0, 0.0], "y", (None, 1.05))
    assert abs(both.radius - 1.05 / 11) <= 1e-15
    only_b = min_perturbation(p, [0.0, 0.0], "y", (None, 1.05), features=["b"])
    assert abs(only_b.radius - 0.105) <= 1e-15 and only_b.witness[0] == 0.0
    only_a = min_perturbation(p, [0.0, 0.0], "y", (None, 1.05), features=["a"])
    assert abs(only_a.radius - 1.05) <= 1e-15 and only_a.witness[1] == 0.0
    assert only_a.leaf == 2  # a > 0.5: the false side
    nothing = min_perturbation(p, [0.0, 0.0], "y", (None, 1.05), features=[])
    assert nothing.radius is None
    assert min_perturbation(p, [0.0, 0.0], "y", (None, None)).radius is None
    # y <= 22 everywhere on the domain: robust.
    assert min_perturbation(p, [0.0, 0.0], "y", (-22.0, 22.0)).radius is None


def test_point_already_outside_has_radius_zero() -> None:
    p = ramp()
    for norm in ("inf", "1", "2"):
        res = min_perturbation(p, [1.0, 1.0], "y", (-5.0, 5.0), norm=norm)  # type: ignore[arg-type]
        assert (res.radius, res.witness, res.leaf, res.value) == (0.0, (1.0, 1.0), 2, 11.0)
    batch = min_perturbation_batch(p, [[1.0, 1.0], [0.0, 0.0]], "y", (-5.0, 5.0))
    assert batch[0].radius == 0.0 and batch[1].radius > 0


def test_transformed_outputs_use_the_deployed_value() -> None:
    leaf = LinearLeaf((LinearOutput(0.0, (Term(0, 1.0),)),))
    tanh = Policy(
        "t",
        [Input("a", low=-3.0, high=3.0)],
        [Output("y", transform=Transform("tanh_affine", -2.0, 2.0))],
        [leaf],
    )
    # y = 2·tanh(a) > 1  <=>  a > atanh(0.5)
    res = min_perturbation(tanh, [0.0], "y", (None, 1.0))
    assert abs(res.radius - math.atanh(0.5)) <= 1e-12 and res.value > 1.0
    # y = 2·tanh(a) never exceeds 2.
    assert min_perturbation(tanh, [0.0], "y", (None, 2.0)).radius is None
    clip = Policy(
        "c",
        [Input("a", low=-3.0, high=3.0)],
        [Output("y", transform=Transform("clip", -1.0, 1.0))],
        [leaf],
    )
    assert min_perturbation(clip, [0.0], "y", (None, 1.0)).radius is None
    assert min_perturbation(clip, [0.0], "y", (None, 0.5)).radius == math.nextafter(0.5, 1)
    # Below the clip's low end: every point is outside.
    assert min_perturbation(clip, [0.0], "y", (1.5, None)).radius == 0.0


def test_bad_questions_are_errors() -> None:
    p = ramp()
    discrete = Policy(
        "d",
        [Input("x", low=0.0, high=1.0)],
        [],
        [CategoricalLeaf((0.25, 0.75))],
        actions=["a", "b"],
    )
    with pytest.raises(IRError):
        min_perturbation(discrete, [0.5], 0, (0.0, 1.0))
    with pytest.raises(IRError):
        min_perturbation(p, [0.0, 0.0], "nope", (0.0, 1.0))
    with pytest.raises(IRError):
        min_perturbation(p, [0.0, 0.0], 3, (0.0, 1.0))
    with pytest.raises(IRError):
        min_perturbation(p, [0.0, 0.0], "y", (1.0, 0.0))
    with pytest.raises(IRError):
        min_perturbation(p, [0.0, 0.0], "y", (math.nan, 1.0))
    with pytest.raises(IRError):
        min_perturbation(p, [0.0, 0.0], "y", (0.0, 1.0), norm="3")  # type: ignore[arg-type]
    with pytest.raises(IRError):
        min_perturbation(p, [0.0, 0.0], "y", (0.0, 1.0), features=["c"])
    with pytest.raises(IRError):
        min_perturbation(p, [0.0, 0.0], "y", (0.0, 1.0), domain={"a": (5.0, 6.0)})
    with pytest.raises(IRError):
        min_perturbation(p, [math.nan, 0.0], "y", (0.0, 1.0))
    with pytest.raises(IRError):
        min_perturbation(p, [0.0, 0.0, 0.0], "y", (0.0, 1.0))
    with pytest.raises(IRError):
        min_perturbation_batch(p, [[0.0, 0.0]], "y", (2.0, 1.0))
    with pytest.raises(IRError):
        min_perturbation(
            Policy("c", [Input("a")], [Output("y")], [ConstantLeaf((1.0,))]),
            [0.0],
            "y",
            (None, 0.0),
            norm="2",
            domain={"b": (0.0, 1.0)},
        )


def test_nan_output_is_not_called_robust() -> None:
    """y = 2a − 2b on an unbounded domain is NaN at a = b = DBL_MAX (inf − inf). NaN is in
    no interval ("NaN counts as outside"), so even with no bound on y some input of the
    domain leaves the allowed range: the answer must not be None (robust everywhere). A
    refusal (IRError) is acceptable; a radius must come with a NaN witness."""
    p = Policy(
        "p",
        [Input("a"), Input("b")],
        [Output("y")],
        [LinearLeaf((LinearOutput(0.0, (Term(0, 2.0), Term(1, -2.0))),))],
    )
    assert math.isnan(evaluate(p, [DBL_MAX, DBL_MAX])[0])
    for allowed in ((None, None), (-1.0, 1.0)):
        try:
            res = min_perturbation(p, [0.0, 0.0], "y", allowed)
        except IRError:
            continue
        assert res.radius is not None, res
        assert outside(np.array([res.value]), allowed)[0]
    # On a bounded domain the same leaf is finite everywhere: an ordinary answer.
    q = p.replace(inputs=[Input("a", low=-1.0, high=1.0), Input("b", low=-1.0, high=1.0)])
    assert min_perturbation(q, [0.0, 0.0], "y", (None, None)).radius is None
    assert min_perturbation(q, [0.0, 0.0], "y", (None, 2.0)).radius == 0.5 + 2**-53


@pytest.mark.parametrize("scale", ["units", {"x": 1.0}, {"x": 1e-300}])
def test_a_perturbation_farther_than_every_double_is_refused_not_called_none(
    scale: object,
) -> None:
    """From x = -DBL_MAX on an unbounded domain the inputs that leave the range lie beyond
    DBL_MAX: through a leaf's crossing (y = x > 0.5) or through a leaf box's own gap (a
    constant leaf from DBL_MAX/2 on). No double is the radius, and "none" (robust
    everywhere) would be wrong: the answer is a refusal that says so, from one point and
    from a batch; from x = 0 the same trees have ordinary answers (but for the tiny unit,
    which puts even that distance beyond every double)."""
    crossing = Policy(
        "crossing",
        [Input("x")],
        [Output("y")],
        [
            Split(0, "<", 0.0, 1, 2),
            ConstantLeaf((-1.0,)),
            LinearLeaf((LinearOutput(0.0, (Term(0, 1.0),)),)),
        ],
    )
    gap = Policy(
        "gap",
        [Input("x")],
        [Output("y")],
        [Split(0, "<", DBL_MAX / 2, 1, 2), ConstantLeaf((0.0,)), ConstantLeaf((1.0,))],
    )
    for policy, outside_already in ((crossing, 1.0), (gap, DBL_MAX)):
        with pytest.raises(IRError, match="farther than the largest double"):
            min_perturbation(policy, [-DBL_MAX], "y", (None, 0.5), scale=scale)
        batch = [[outside_already], [-DBL_MAX]]  # radius 0, then no double
        with pytest.raises(IRError, match=r"point 1: .* farther than the largest double"):
            min_perturbation_batch(policy, batch, "y", (None, 0.5), scale=scale)
        if scale == {"x": 1e-300}:
            continue
        near = min_perturbation(policy, [0.0], "y", (None, 0.5), scale=scale)
        assert near.witness is not None and evaluate(policy, near.witness)[0] > 0.5
        assert near.radius == near.witness[0]  # from 0, the distance is the witness


def test_l2_radius_of_a_tiny_perturbation_is_not_zero() -> None:
    """From x = 0 the output leaves at the next double, 5e-324 away: the L2 (and L1) radius
    is that distance, not 0 (radius 0 means x itself is already outside)."""
    p = Policy(
        "p",
        [Input("x", low=-1.0, high=1.0)],
        [Output("y")],
        [Split(0, "<=", 0.0, 1, 2), ConstantLeaf((0.0,)), ConstantLeaf((1.0,))],
    )
    for norm in ("inf", "1", "2"):
        res = min_perturbation(p, [0.0], "y", (None, 0.5), norm=norm)  # type: ignore[arg-type]
        assert res.witness == (5e-324,) and res.radius == 5e-324, (norm, res)


@pytest.mark.parametrize("coef", [1.0, 1e-6, 1e-200, 1e6])
def test_norms_agree_in_one_dimension_at_any_scale(coef: float) -> None:
    """One input: every norm of a move is its length, so the L1, L2 and L∞ radii are equal
    (up to cvxpy's tolerance: 1e-6, as in the per-leaf comparison): y = coef·x on [-3, 0]
    from x = -1 first exceeds -coef/2 just past x = -1/2, whatever the coefficient's scale
    (a solver left unscaled reads coef·x >= rhs with coef = 1e-200 as met anywhere)."""
    p = Policy(
        "p",
        [Input("x", low=-3.0, high=0.0)],
        [Output("y")],
        [LinearLeaf((LinearOutput(0.0, (Term(0, coef),)),))],
    )
    exact = min_perturbation(p, [-1.0], "y", (None, -coef / 2)).radius
    assert exact is not None and abs(exact - 0.5) <= 1e-15
    for norm in ("1", "2"):
        res = min_perturbation(p, [-1.0], "y", (None, -coef / 2), norm=norm)  # type: ignore[arg-type]
        assert res.radius is not None and abs(res.radius - exact) <= 1e-6 * exact, (norm, res)
