"""``verify.output_range`` (and ``reachable_actions``) cross-checked by independent methods.

- Dense sampling plus every vertex of every leaf's float box (rebuilt by the test's own
  walk over the tree, see ``tests.support.verify_helpers``): within one leaf the float64 output is
  monotone in each input, so the extremes over the region are among those vertices, and the
  reported bounds must equal (==) the sampled extremes, never be exceeded by a sample, and
  come with a witness the reference evaluator replays.
- z3 Optimize on an If-then-else encoding of the tree over the reals, with the float64 gaps
  next to each threshold excluded, so that the real optimum is the float one up to the
  rounding of the leaf arithmetic.
- dtai-veritas on scikit-learn regression trees imported with ``from_sklearn``.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
import z3
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.tree import DecisionTreeRegressor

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
    from_sklearn,
    leaf_boxes,
    leaf_index,
)
from tests.support.strategies import policies, threshold_probes
from tests.support.verify_helpers import (
    DBL_MAX,
    continuous_policies,
    inside,
    leaf_affine,
    leaf_float_boxes,
    region,
    sub_boxes,
    uniform_in,
    vertices,
)
from verify.ranges import output_range, reachable_actions


def same_value(a: float, b: float) -> bool:
    """Equal as floats (== , so 0.0 and -0.0 agree), or both NaN."""
    return (math.isnan(a) and math.isnan(b)) or a == b


def region_points(policy: Policy, box: dict | None, seed: int) -> np.ndarray:
    """Every vertex of every leaf's float box, random points in each leaf box and in the
    whole region, and the thresholds with their float neighbours; all inside the region."""
    rng = np.random.default_rng(seed)
    lo, hi = region(policy, box)  # type: ignore[misc]
    parts = [uniform_in(lo, hi, rng, 300)]
    for fb in leaf_float_boxes(policy, box).values():
        parts.append(vertices(fb.lo, fb.hi))
        parts.append(uniform_in(fb.lo, fb.hi, rng, 20))
    probes = threshold_probes(policy, rng, inside=False)
    parts.append(probes)
    X = np.concatenate(parts)
    return X[inside(X, lo, hi)]


def check_output_range(policy: Policy, box: dict | None, seed: int) -> None:
    reg = region(policy, box)
    if reg is None:
        with pytest.raises(IRError):
            output_range(policy, box)
        return
    boxes = leaf_float_boxes(policy, box)
    assert boxes, "every double of a non-empty region reaches some leaf"
    # The test's own walk agrees with icct.ir.leaf_boxes (a check of the oracle itself).
    ref = leaf_boxes(policy, box)
    assert list(ref) == list(boxes)
    for leaf, fb in boxes.items():
        bounds = np.array([iv.float_bounds() for iv in ref[leaf]])
        assert (bounds[:, 0] == fb.lo).all() and (bounds[:, 1] == fb.hi).all()

    ranges = output_range(policy, box)
    assert [r.output for r in ranges] == list(policy.output_names)
    X = region_points(policy, box, seed)
    Y = evaluate(policy, X)
    for j, rng_j in enumerate(ranges):
        y = Y[:, j]
        # NaN (inf − inf in a leaf sum, only on huge or unbounded boxes) is unordered: where
        # some input gives it, both bounds must be NaN. NaN reachable anywhere implies NaN
        # at a vertex (push the prefix sum to its infinite end, the cancelling term to its
        # own), so the vertices decide it.
        nan = bool(np.isnan(y).any())
        for ext, upward in ((rng_j.min, False), (rng_j.max, True)):
            w = np.array(ext.witness)
            assert inside(w[None], *reg)[0], "witness outside box ∩ domain"
            assert leaf_index(policy, w) == ext.leaf
            assert ext.leaf in boxes
            assert same_value(float(evaluate(policy, w)[j]), ext.value), "witness replay"
            assert math.isnan(ext.value) == nan, (j, upward, ext)
            if nan:
                continue
            sampled = float(y.max() if upward else y.min())
            assert sampled == ext.value, (j, upward, sampled, ext)
            # open_end: the witness sits on a strict split's end that its coefficient
            # pushes towards (so in real arithmetic the bound is not attained there).
            fb = boxes[ext.leaf]
            _, coef = leaf_affine(policy, ext.leaf, j)
            c = coef if upward else -coef
            at_open = ((c > 0) & fb.open_hi & (w == fb.hi)) | ((c < 0) & fb.open_lo & (w == fb.lo))
            assert ext.open_end == bool(at_open.any()), (ext, fb)


@settings(max_examples=200, deadline=None)
@given(continuous_policies(), st.integers(0, 2**32 - 1))
def test_output_range_equals_sampling_and_leaf_box_vertices(policy: Policy, seed: int) -> None:
    check_output_range(policy, None, seed)


@settings(max_examples=150, deadline=None)
@given(st.data(), st.integers(0, 2**32 - 1))
def test_output_range_over_random_sub_boxes(data: st.DataObject, seed: int) -> None:
    policy = data.draw(continuous_policies(max_depth=4))
    box = data.draw(sub_boxes(policy))
    check_output_range(policy, box, seed)


# ---------------------------------------------------------------------------------------
# z3 Optimize


def z3_real(v: float) -> z3.ArithRef:
    f = Fraction(v)
    return z3.Q(f.numerator, f.denominator)


def z3_extremes(policy: Policy, j: int) -> tuple[Fraction, Fraction]:
    """Real min and max of output j's leaf value over the domain, by z3 Optimize.

    The tree is an If-then-else over z3 Reals. Inputs are doubles, so no input lies
    strictly between a threshold and its float neighbour on the other side; excluding those
    open gaps makes the real feasible set of every leaf the closed box of its float bounds,
    and the real optimum is attained at the same vertex as the float one."""
    xs = [z3.Real(f"x{i}") for i in range(len(policy.inputs))]
    constraints = []
    for x, inp in zip(xs, policy.inputs, strict=True):
        constraints += [x >= z3_real(inp.low), x <= z3_real(inp.high)]

    def expr(k: int) -> z3.ArithRef:
        node = policy.nodes[k]
        if isinstance(node, Split):
            x, t = xs[node.feature], node.threshold
            if node.op == "<=":
                cond = x <= z3_real(t)
                constraints.append(z3.Or(cond, x >= z3_real(math.nextafter(t, math.inf))))
            else:
                cond = x < z3_real(t)
                constraints.append(
                    z3.Or(x <= z3_real(math.nextafter(t, -math.inf)), x >= z3_real(t))
                )
            return z3.If(cond, expr(node.true), expr(node.false))
        bias, coef = leaf_affine(policy, k, j)
        return z3.Sum([z3_real(bias)] + [z3_real(c) * xs[i] for i, c in enumerate(coef) if c != 0])

    tree = expr(0)
    found = []
    for goal in ("min", "max"):
        opt = z3.Optimize()
        opt.add(*constraints)
        opt.minimize(tree) if goal == "min" else opt.maximize(tree)
        assert opt.check() == z3.sat
        found.append(opt.model().eval(tree, model_completion=True).as_fraction())
    return found[0], found[1]


def real_transform(transform: Transform, u: float) -> float:
    """The transform in real arithmetic (math.tanh), independent of icct.ir."""
    if transform.kind == "identity":
        return u
    low, high = float(transform.low), float(transform.high)  # type: ignore[arg-type]
    if transform.kind == "clip":
        return min(max(u, low), high)
    return low + (math.tanh(u) + 1) / 2 * (high - low)


@settings(max_examples=25, deadline=None)
@given(continuous_policies(max_depth=3, max_inputs=3, bounded=True))
def test_output_range_equals_z3_optimize(policy: Policy) -> None:
    """Tolerance: z3 is exact real arithmetic, the IR float64; at a common vertex they
    differ by the rounding of a few products and sums of magnitude <= ~100, far below the
    1e-9 relative (absolute below 1) allowed here. Transforms are monotone, so the deployed
    extreme is the transform of the leaf-value extreme."""
    for j, (r, out) in enumerate(zip(output_range(policy), policy.outputs, strict=True)):
        lo, hi = z3_extremes(policy, j)
        for ours, real in ((r.min.value, lo), (r.max.value, hi)):
            expected = real_transform(out.transform, float(real))
            assert abs(ours - expected) <= 1e-9 * max(1.0, abs(expected)), (j, ours, real)


# ---------------------------------------------------------------------------------------
# Discrete policies


@settings(max_examples=80, deadline=None)
@given(st.data())
def test_reachable_actions_are_the_argmax_of_the_reachable_leaves(data: st.DataObject) -> None:
    policy = data.draw(policies(discrete=True))
    box = data.draw(sub_boxes(policy))
    reg = region(policy, box)
    if reg is None:
        with pytest.raises(IRError):
            reachable_actions(policy, box)
        return
    boxes = leaf_float_boxes(policy, box)
    first: dict[int, int] = {}
    for leaf in boxes:  # ascending node id
        node = policy.nodes[leaf]
        assert isinstance(node, CategoricalLeaf)
        first.setdefault(int(np.argmax(node.probs)), leaf)
    found = reachable_actions(policy, box)
    assert [a.action for a in found] == [policy.actions[k] for k in sorted(first)]
    for a in found:
        k = policy.actions.index(a.action)
        assert a.leaf == first[k]
        w = np.array(a.witness)
        assert inside(w[None], *reg)[0]
        assert leaf_index(policy, w) == a.leaf and evaluate(policy, w) == k
    with pytest.raises(IRError):
        output_range(policy, box)


# ---------------------------------------------------------------------------------------
# dtai-veritas on scikit-learn trees


def veritas_bounds(
    at: object, box: dict[int, tuple[float | None, float | None]]
) -> tuple[float, float, float, float]:
    """(min, max) by veritas's best-first search, and (min, max) of the leaf values of
    its tree pruned to the box. ``box`` holds closed float64 intervals, converted to
    veritas's half-open [lo, hi) reals as [lo, nextafter(hi, inf)): with double thresholds
    that is the same set of doubles, and reachability of a leaf is the same for the reals
    as for the doubles."""
    import veritas

    vbox = {}
    for f, (lo, hi) in box.items():
        if f > at.get_maximum_feat_id():  # type: ignore[attr-defined]
            continue  # veritas rejects features its trees do not use; they change nothing
        lo_ = -math.inf if lo is None else lo
        hi_ = math.inf if hi is None else math.nextafter(hi, math.inf)
        vbox[f] = veritas.Interval(lo_, hi_)
    result = []
    for heuristic in (veritas.HeuristicType.MIN_OUTPUT, veritas.HeuristicType.MAX_OUTPUT):
        search = veritas.Config(heuristic).get_search(at, vbox)
        while not search.is_optimal():
            search.steps(100)
        result.append(search.get_solution(0).output)
    # (Tree.find_minmax_leaf_value gives min 0.0 on a pruned tree that is a single leaf,
    # so read the pruned tree's leaves instead.)
    pruned = at.prune(vbox)[0]
    values = [pruned.get_leaf_value(leaf, 0) for leaf in pruned.get_leaf_ids()]
    return result[0], result[1], min(values), max(values)


def f32_around(t: float) -> tuple[float, float]:
    """The float32 values either side of a float64 threshold: f <= t < g."""
    f = np.float32(t)
    if float(f) > t:
        f = np.nextafter(f, np.float32(-np.inf))
    return float(f), float(np.nextafter(f, np.float32(np.inf)))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 4), st.integers(1, 7))
def test_output_range_equals_veritas_on_sklearn_trees(seed: int, n: int, depth: int) -> None:
    """scikit-learn decides ``float32(x) <= t``; veritas is given ``x < nextafter(t)``, i.e.
    ``x <= t`` on doubles; from_sklearn rewrites each split so that the IR decides exactly as
    scikit-learn for every double. The two trees agree on every float32 input, so box ends
    are float32 values (here: the float32 values either side of each threshold, the
    tightest boxes that separate leaves, and random float32 values): then the leaves a box
    reaches are the same in both (each leaf's interval, if it meets the box, contains a
    float32 value of it), and so are the bounds, which are leaf values, bit for bit."""
    import veritas

    rng = np.random.default_rng(seed)
    X = rng.normal(size=(200, n)) * rng.choice([0.1, 1.0, 100.0], size=n)
    X[rng.random(X.shape) < 0.3] = 0.0  # repeated values: thresholds between close values
    y = np.sin(X @ rng.normal(size=n)) + 0.1 * rng.normal(size=200)
    est = DecisionTreeRegressor(max_depth=depth, random_state=seed % 1000).fit(X, y)
    policy = from_sklearn(est)
    at = veritas.get_addtree(est, silent=True)
    tree = est.tree_
    ends: dict[int, list[float]] = {f: [] for f in range(n)}
    for k in range(tree.node_count):
        if tree.children_left[k] != -1:
            ends[int(tree.feature[k])] += f32_around(float(tree.threshold[k]))
    for f in range(n):
        ends[f] += [float(np.float32(v)) for v in rng.choice(X[:, f], 3)]

    boxes: list[dict[int, tuple[float | None, float | None]]] = [{}]
    for _ in range(8):
        box = {}
        for f in range(n):
            if rng.random() < 0.7:
                lo, hi = sorted(rng.choice(ends[f], 2))
                box[f] = (
                    None if rng.random() < 0.15 else float(lo),
                    None if rng.random() < 0.15 else float(hi),
                )
        boxes.append(box)
    for box in boxes:
        ours = output_range(policy, {f"x{f}": b for f, b in box.items()})[0]
        smin, smax, pmin, pmax = veritas_bounds(at, box)
        assert (ours.min.value, ours.max.value) == (pmin, pmax), box
        # veritas's search reports its optimum a few 1e-18 off the leaf value on some
        # boxes (its own arithmetic: e.g. 0.3282160634277458 for the leaf value
        # 0.3282160634277459), so bit-equality is checked against the leaves of veritas's
        # tree pruned to the box above, and the search only to 1e-12.
        assert abs(smin - pmin) <= 1e-12 and abs(smax - pmax) <= 1e-12
        for ext in (ours.min, ours.max):
            assert est.predict(np.array([ext.witness]))[0] == ext.value


# ---------------------------------------------------------------------------------------
# Edge cases


def one_input(
    op: str, leaf_true: object, leaf_false: object, transform: Transform | None = None
) -> Policy:
    return Policy(
        "p",
        [Input("x", low=0.0, high=2.0)],
        [Output("y", transform=transform or Transform())],
        [Split(0, op, 1.0, 1, 2), leaf_true, leaf_false],
    )


def linear(bias: float, coef: float) -> LinearLeaf:
    return LinearLeaf((LinearOutput(bias, (Term(0, coef),)),))


def test_strict_split_open_end_attains_the_max() -> None:
    """x < 1 sends [0, 1) to y = x: the float max is the double below 1, a supremum in
    real arithmetic; the false side's y = -x has its max -1 at the closed end x = 1."""
    (r,) = output_range(one_input("<", linear(0.0, 1.0), linear(0.0, -1.0)))
    below_one = math.nextafter(1.0, 0.0)
    assert (r.max.value, r.max.witness, r.max.leaf, r.max.open_end) == (
        below_one,
        (below_one,),
        1,
        True,
    )
    assert (r.min.value, r.min.witness, r.min.leaf, r.min.open_end) == (-2.0, (2.0,), 2, False)


def test_closed_split_end_is_attained() -> None:
    (r,) = output_range(one_input("<=", linear(0.0, 1.0), linear(0.0, -1.0)))
    assert (r.max.value, r.max.witness, r.max.leaf, r.max.open_end) == (1.0, (1.0,), 1, False)
    above_one = math.nextafter(1.0, 2.0)
    # The false side of x <= 1 is (1, 2]: y = -x is largest next to the open end.
    p = one_input("<=", ConstantLeaf((-5.0,)), linear(0.0, -1.0))
    (r,) = output_range(p)
    assert (r.max.value, r.max.witness, r.max.leaf, r.max.open_end) == (
        -above_one,
        (above_one,),
        2,
        True,
    )


def test_transforms_map_the_leaf_extremes() -> None:
    p = one_input("<=", linear(0.0, 3.0), ConstantLeaf((-4.0,)), Transform("clip", -1.0, 2.5))
    (r,) = output_range(p)
    assert (r.min.value, r.max.value) == (-1.0, 2.5)
    p = one_input(
        "<=", linear(0.0, 3.0), ConstantLeaf((-4.0,)), Transform("tanh_affine", -1.0, 1.0)
    )
    (r,) = output_range(p)
    assert r.max.value == -1.0 + (0.5 * (math.tanh(3.0) + 1.0)) * 2.0
    assert r.min.value == -1.0 + (0.5 * (math.tanh(-4.0) + 1.0)) * 2.0


def test_box_that_misses_the_domain_is_an_error() -> None:
    p = one_input("<=", ConstantLeaf((1.0,)), ConstantLeaf((2.0,)))
    with pytest.raises(IRError):
        output_range(p, {"x": (3.0, 4.0)})
    with pytest.raises(IRError):
        output_range(p, {"nope": (0.0, 1.0)})
    (r,) = output_range(p, {"x": (1.5, None)})
    assert (r.min.value, r.max.value) == (2.0, 2.0)


def test_discrete_policy_is_an_error() -> None:
    p = Policy(
        "d",
        [Input("x", low=0.0, high=1.0)],
        [],
        [CategoricalLeaf((0.25, 0.75))],
        actions=["a", "b"],
    )
    with pytest.raises(IRError):
        output_range(p)
    assert [a.action for a in reachable_actions(p)] == ["b"]
    with pytest.raises(IRError):
        reachable_actions(one_input("<=", ConstantLeaf((1.0,)), ConstantLeaf((2.0,))))


def test_nan_anywhere_in_the_region_is_reported() -> None:
    """y = 2a − 2b on an unbounded domain: at a = b = DBL_MAX the controller computes
    inf − inf = NaN, a deployed output inside the domain. The bounds' own rule is "NaN wins"
    (verify.ranges: the deployed output is NaN there), so neither bound may be a number."""
    p = Policy(
        "p",
        [Input("a"), Input("b")],
        [Output("y")],
        [LinearLeaf((LinearOutput(0.0, (Term(0, 2.0), Term(1, -2.0))),))],
    )
    assert math.isnan(evaluate(p, [DBL_MAX, DBL_MAX])[0])
    (r,) = output_range(p)
    assert math.isnan(r.max.value) and math.isnan(r.min.value), r
