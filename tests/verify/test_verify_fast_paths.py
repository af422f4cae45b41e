"""The array fast paths of ``verify`` and ``icct.ir.evaluate`` against the exact paths they
replaced, bit for bit, on hypothesis-generated trees and points (thresholds and their
neighbouring doubles, open split ends, unbounded inputs, NaN-capable leaves).

The exact paths are kept in ``tests.support.exact_paths``: regions by walking the tree with each
box, output_range one leaf region at a time, and the L∞ closed form over every pair of
point and leaf. "Bit for bit" means the same doubles (``-0.0`` is not ``0.0``), the same
witnesses, leaves and flags.
"""

from __future__ import annotations

import math
import struct
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import verify.nearest
import verify.ranges
import verify.robustness
from icct.ir import (
    Box,
    ConstantLeaf,
    Input,
    Interval,
    IRError,
    LinearLeaf,
    LinearOutput,
    Output,
    Policy,
    Split,
    Term,
    Transform,
    domain_box,
    evaluate,
    leaf_index,
    load,
)
from icct.ir.evaluate import _FEW
from icct.ir.floats import DBL_MAX, float_up
from tests.support.exact_paths import exact_linf_batch, exact_output_range, walked_regions
from tests.support.strategies import policies, probes
from tests.support.verify_helpers import continuous_policies, leaf_float_boxes, sub_boxes
from verify.ranges import output_range, output_ranges
from verify.regions import _walk_levels, _walk_nodes, float_box, regions
from verify.robustness import min_perturbation, min_perturbation_batch

# ---------------------------------------------------------------------------------------
# Helpers


def bits(v: float | None) -> bytes | None:
    """The exact double (``-0.0`` differs from ``0.0``; every NaN is one NaN)."""
    if v is None:
        return None
    return b"nan" if math.isnan(v) else struct.pack("<d", v)


def same_array(a: np.ndarray, b: np.ndarray) -> bool:
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    if a.dtype == bool or a.dtype.kind in "iu":
        return bool(np.array_equal(a, b))
    nan = np.isnan(a)
    return bool(
        (nan == np.isnan(b)).all()
        and np.array_equal(a[~nan].view(np.int64), b[~nan].view(np.int64))
    )


@st.composite
def open_boxes(draw: st.DrawFn, policy: Policy) -> Box | dict | None:
    """None, a mapping (closed ends), or a Box whose ends are thresholds of the tree, their
    neighbouring doubles or random numbers, each end open or closed or unbounded."""
    kind = draw(st.sampled_from(["none", "mapping", "box", "box"]))
    if kind == "none":
        return None
    if kind == "mapping":
        return draw(sub_boxes(policy))
    marks = sorted(
        {float(n.threshold) for n in policy.nodes if isinstance(n, Split)} | {-1.0, 0.0, 1.0}
    )
    near = [
        v for t in marks for v in (math.nextafter(t, -math.inf), t, math.nextafter(t, math.inf))
    ]
    ends = st.sampled_from(near) | st.floats(-3, 3, allow_nan=False)
    intervals = []
    for _ in policy.inputs:
        lo = draw(st.none() | ends)
        hi = draw(st.none() | ends)
        if lo is not None and hi is not None and lo > hi:
            lo, hi = hi, lo
        intervals.append(
            Interval(
                -math.inf if lo is None else lo,
                math.inf if hi is None else hi,
                draw(st.booleans()),
                draw(st.booleans()),
            )
        )
    return Box(tuple(intervals))


def meets_domain(policy: Policy, box: Box | dict | None) -> bool:
    try:
        domain_box(policy, box)
    except IRError:
        return False
    return True


# ---------------------------------------------------------------------------------------
# Regions


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_regions_of_a_box_are_the_walk_with_that_box(data: st.DataObject) -> None:
    """Clipping the domain's leaf arrays to a box gives what walking the tree with the box
    gives: the same leaves, float bounds and open flags."""
    policy = data.draw(policies())
    box = data.draw(open_boxes(policy))
    if not meets_domain(policy, box):
        with pytest.raises(IRError):
            regions(policy, box)
        return
    got, want = regions(policy, box), walked_regions(policy, box)
    for name in ("leaf", "lo", "hi", "open_low", "open_high", "bias", "coef"):
        assert same_array(getattr(got, name), getattr(want, name)), name
    assert got.terms == want.terms


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_level_walk_equals_node_walk(data: st.DataObject) -> None:
    policy = data.draw(policies(max_depth=6))
    box = data.draw(open_boxes(policy))
    if not meets_domain(policy, box):
        return
    start = float_box(domain_box(policy, box))
    from verify.regions import node_arrays

    levels = _walk_levels(node_arrays(policy), start)
    nodes = _walk_nodes(policy, start)
    assert levels[0] == nodes[0]
    for a, b in zip(levels[1:], nodes[1:], strict=True):
        assert same_array(a, b)


# ---------------------------------------------------------------------------------------
# output_range / output_ranges


def assert_same_ranges(got: tuple, want: tuple) -> None:
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        assert (g.output, g.method) == (w.output, w.method)
        for a, b in ((g.min, w.min), (g.max, w.max)):
            assert bits(a.value) == bits(b.value), (a, b)
            assert [bits(v) for v in a.witness] == [bits(v) for v in b.witness], (a, b)
            assert (a.leaf, a.open_end) == (b.leaf, b.open_end), (a, b)


@pytest.mark.parametrize(
    ("exact_rows", "small_leaves"),
    [
        (verify.ranges._EXACT_ROWS, verify.ranges._SMALL_LEAVES),
        (verify.ranges._EXACT_ROWS, 0),
        (0, 0),
    ],
)
@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)  # one setting per run
@given(data=st.data())
def test_output_ranges_equal_the_exact_path(
    exact_rows: int, small_leaves: int, data: st.DataObject, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Many boxes at once, each answered as the region-by-region path answers it: by the
    Python-float path of small trees (the default for these trees), by the array path
    (small_leaves 0), and with the numpy-tanh preselection forced on every tanh_affine
    output (exact_rows 0)."""
    monkeypatch.setattr(verify.ranges, "_EXACT_ROWS", exact_rows)
    monkeypatch.setattr(verify.ranges, "_SMALL_LEAVES", small_leaves)
    monkeypatch.setattr(verify.few_leaves, "ARRAY_BOXES", 0)  # generated from the first box
    policy = data.draw(continuous_policies(max_depth=data.draw(st.integers(1, 6))))
    boxes = [
        b
        for b in data.draw(st.lists(open_boxes(policy), min_size=1, max_size=5))
        if meets_domain(policy, b)
    ]
    got = output_ranges(policy, boxes)
    assert len(got) == len(boxes)
    for box, ranges in zip(boxes, got, strict=True):
        assert_same_ranges(ranges, exact_output_range(policy, box))
        assert_same_ranges(output_range(policy, box), ranges)


EDGE_POINTS = [-2.0, -1.0, -0.0, 0.0, 0.5, 1.0, 2.0, 1e-300, -1e-300, 5e-324, -5e-324]
EDGE_COEFS = [0.0, -0.0, 1.0, -1.0, 2.5, -3.0, 1e308, -1e308, 1e-320, 5e-324, -5e-324]
EDGE_BIASES = [0.0, -0.0, 1.0, -1.0, 0.5, 1e308, -1e308]


@st.composite
def edge_policies(draw: st.DrawFn) -> Policy:
    """Small trees whose numbers are the awkward ones: signed zeros and subnormals as
    thresholds, domain ends and coefficients, zero coefficients, biases near DBL_MAX."""
    from icct.ir import ConstantLeaf, Input, LinearLeaf, LinearOutput, Output, Term, Transform

    n, m = draw(st.integers(1, 3)), draw(st.integers(1, 2))
    inputs = []
    for i in range(n):
        lo = draw(st.sampled_from([None, -2.0, -1.0, -0.0, 0.0]))
        hi = draw(st.sampled_from([None, -0.0, 0.0, 1.0, 2.0]))
        if lo is not None and hi is not None and lo > hi:
            lo, hi = hi, lo
        inputs.append(Input(f"x{i}", low=lo, high=hi))
    outputs = []
    for j in range(m):
        kind = draw(st.sampled_from(["identity", "clip", "tanh_affine"]))
        low = draw(st.sampled_from([-1.0, -0.0, 0.0, 0.5]))
        width = draw(st.sampled_from([0.0, 1.0, 2.0] if kind == "clip" else [1.0, 2.0]))
        transform = Transform() if kind == "identity" else Transform(kind, low, low + width)
        outputs.append(Output(f"y{j}", transform=transform))
    nodes: list[object] = []

    def grow(depth: int) -> int:
        me = len(nodes)
        nodes.append(None)
        if depth == 0 or draw(st.integers(0, 9)) == 0:
            if draw(st.booleans()):
                nodes[me] = ConstantLeaf(
                    tuple(draw(st.sampled_from(EDGE_BIASES)) for _ in range(m))
                )
            else:
                outs = []
                for _ in range(m):
                    features = draw(st.lists(st.integers(0, n - 1), max_size=n, unique=True))
                    terms = tuple(Term(f, draw(st.sampled_from(EDGE_COEFS))) for f in features)
                    outs.append(LinearOutput(draw(st.sampled_from(EDGE_BIASES)), terms))
                nodes[me] = LinearLeaf(tuple(outs))
            return me
        feature = draw(st.integers(0, n - 1))
        op = draw(st.sampled_from(["<", "<="]))
        threshold = draw(st.sampled_from(EDGE_POINTS))
        true, false = grow(depth - 1), grow(depth - 1)
        nodes[me] = Split(feature, op, threshold, true, false)
        return me

    grow(draw(st.integers(1, 5)))
    return Policy("edges", tuple(inputs), tuple(outputs), tuple(nodes))  # type: ignore[arg-type]


def assert_small_path_is_the_array_path(
    policy: Policy, boxes: list, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``output_ranges`` of ``boxes`` by the path they take, bit for bit the array path's."""
    small = output_ranges(policy, boxes)
    with monkeypatch.context() as m:  # for this example only: the next takes its own path
        m.setattr(verify.ranges, "_SMALL_LEAVES", 0)
        array = output_ranges(policy, boxes)
    for got, want in zip(small, array, strict=True):
        assert_same_ranges(got, want)


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_small_trees_in_python_floats_equal_the_array_path_on_awkward_numbers(
    data: st.DataObject, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The Python-float path against the array path, bit for bit, where the two could part:
    -0.0 against 0.0 at every end and threshold, zero and subnormal coefficients, open ends
    from strict splits, boxes ending on thresholds."""
    monkeypatch.setattr(verify.few_leaves, "ARRAY_BOXES", 0)
    policy = data.draw(edge_policies())
    ends = st.sampled_from([None, *EDGE_POINTS])
    boxes: list[Box | dict | None] = []
    for _ in range(data.draw(st.integers(1, 3))):
        box = {}
        for inp in policy.inputs:
            a, b = data.draw(ends), data.draw(ends)
            if a is not None and b is not None and a > b:
                a, b = b, a
            box[inp.name] = (a, b)
        boxes.append(box if data.draw(st.booleans()) else data.draw(open_boxes(policy)))
    boxes = [b for b in boxes if meets_domain(policy, b)]
    if not boxes:
        return
    assert_small_path_is_the_array_path(policy, boxes, monkeypatch)


@settings(
    max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    terms=st.sampled_from([199, 200, 300, verify.few_leaves.MAX_TERMS + 1]),
    seed=st.integers(0, 2**32 - 1),
    kind=st.sampled_from(["identity", "clip", "tanh_affine"]),
)
def test_wide_leaves_equal_the_array_path(
    terms: int, seed: int, kind: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Leaf sums of hundreds of terms (Python's parser refuses 200 nested parentheses; above
    ``MAX_TERMS`` the array path is taken), bit for bit as the array path."""
    monkeypatch.setattr(verify.few_leaves, "ARRAY_BOXES", 0)
    rng = np.random.default_rng(seed)
    coefs = rng.choice([1.0, -1.0, 0.0, -0.0, 0.3, -2.5], size=(2, terms)).tolist()
    inputs = tuple(Input(f"x{i}", low=-1.0, high=1.0) for i in range(terms))
    transform = Transform(kind) if kind == "identity" else Transform(kind, -2.0, 3.0)

    def leaf(row: list[float]) -> LinearLeaf:
        return LinearLeaf((LinearOutput(0.5, tuple(Term(i, c) for i, c in enumerate(row))),))

    policy = Policy(
        "wide",
        inputs,
        (Output("y", transform=transform),),
        (Split(0, "<=", 0.0, 1, 2), leaf(coefs[0]), leaf(coefs[1])),
    )
    starts = rng.uniform(-1.0, 0.5, size=(3, terms))
    boxes = [{f"x{i}": (a, a + 0.5) for i, a in enumerate(row.tolist())} for row in starts]
    assert_small_path_is_the_array_path(policy, boxes, monkeypatch)


@pytest.mark.parametrize(
    "source",
    [
        'def pick(blo, bhi):\n    return "x"\n',
        "def pick(blo, bhi):\n    return __import__\n",
        "def pick(blo, bhi):\n    return (inf)\n",
    ],
)
def test_generated_code_runs_only_with_numbers_and_fixed_names(source: str) -> None:
    """A string, or any name but the generator's own, stops the source before it runs."""
    with pytest.raises(RuntimeError, match="generated code holds"):
        verify.few_leaves._compiled(source, "pick")


def test_names_from_the_file_do_not_reach_the_generated_code(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Input and output names that are code elsewhere give the same bounds as plain ones."""
    monkeypatch.setattr(verify.few_leaves, "ARRAY_BOXES", 0)
    hostile = ['__import__("os")', "x0\nimport os", "_tanh"]
    plain = ["p", "q", "r"]
    ranges = []
    for names in (hostile, plain):
        policy = Policy(
            "n",
            tuple(Input(n, low=-1.0, high=1.0) for n in names[:2]),
            (Output(names[2], transform=Transform("tanh_affine", -1.0, 1.0)),),
            (
                Split(0, "<", 0.25, 1, 2),
                LinearLeaf((LinearOutput(0.5, (Term(1, -2.0), Term(0, 3.0))),)),
                LinearLeaf((LinearOutput(-0.5, (Term(0, 1.0),)),)),
            ),
        )
        ranges.append(output_range(policy, {names[0]: (-0.5, 0.75)}))
    for got, want in zip(*ranges, strict=True):
        assert (bits(got.min.value), got.min.witness) == (bits(want.min.value), want.min.witness)
        assert (bits(got.max.value), got.max.witness) == (bits(want.max.value), want.max.witness)


def test_code_is_generated_for_a_policy_asked_many_times_only(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A policy's first ``ARRAY_BOXES`` boxes take the array path (no compiling); the next
    ones the generated code, with the same answers."""
    made: list[str] = []
    real = verify.few_leaves._compiled

    def spy(source: str, name: str) -> object:
        made.append(name)
        return real(source, name)

    monkeypatch.setattr(verify.few_leaves, "_compiled", spy)
    policy = load(Path(__file__).resolve().parents[2] / "examples" / "inverted_pendulum.json")
    first = [output_range(policy) for _ in range(verify.few_leaves.ARRAY_BOXES)]
    assert made == []
    later = output_range(policy)
    assert "pick" in made
    for got, want in zip(later, first[0], strict=True):
        assert_same_ranges((got,), (want,))


@pytest.mark.parametrize("low", [-1.0, -0.0, 0.0, 0.5])
@pytest.mark.parametrize("high", [-0.5, -0.0, 0.0, 1.0])
def test_nearest_zero_is_numpys_clip_with_signed_zeros(low: float, high: float) -> None:
    if low > high:
        return
    want = np.clip(0.0, np.array([low]), np.array([high]))[0]
    assert bits(verify.few_leaves._nearest_zero(low, high)) == bits(float(want))


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_evaluate_rows_is_evaluate(data: st.DataObject) -> None:
    """The list form of the few-rows evaluator, and its form for one output per row: the
    same leaves and the same doubles."""
    from icct.ir import evaluate_row_outputs, evaluate_rows

    policy = data.draw(continuous_policies(max_depth=4))
    X = probes(policy, data.draw(st.integers(0, 2**32 - 1)), count=8)
    X = X[data.draw(st.integers(0, max(0, len(X) - _FEW))) :][:_FEW]
    leaves, values = evaluate_rows(policy, X.tolist())
    assert leaves == leaf_index(policy, X).tolist()
    Y = evaluate(policy, X)
    assert same_array(np.array(values, dtype=np.float64).reshape(X.shape[0], -1), Y)
    outputs = [data.draw(st.integers(0, len(policy.outputs) - 1)) for _ in range(len(X))]
    leaves_j, values_j = evaluate_row_outputs(policy, X.tolist(), outputs)
    assert leaves_j == leaves
    assert same_array(
        np.array(values_j, dtype=np.float64), Y[np.arange(len(X)), outputs].reshape(-1)
    )


def test_row_evaluators_refuse_discrete_policies() -> None:
    from icct.ir import CategoricalLeaf, evaluate_row_outputs, evaluate_rows

    policy = Policy("d", [Input("x")], [], [CategoricalLeaf((1.0,))], actions=["a"])
    with pytest.raises(IRError, match="evaluate_rows is for continuous"):
        evaluate_rows(policy, [[0.0]])
    with pytest.raises(IRError, match="evaluate_row_outputs is for continuous"):
        evaluate_row_outputs(policy, [[0.0]], [0])


def test_output_ranges_refuse_what_output_range_refuses() -> None:
    from tests.verify.test_verify_ranges import linear, one_input

    p = one_input("<=", linear(0.0, 1.0), linear(0.0, -1.0))
    with pytest.raises(IRError, match="does not meet"):
        output_ranges(p, [{"x": (0.0, 1.0)}, {"x": (5.0, 6.0)}])
    with pytest.raises(IRError, match="unknown input"):
        output_ranges(p, [{"y": (0.0, 1.0)}])
    with pytest.raises(IRError, match="pair"):
        output_ranges(p, [{"x": 3.0}])


# ---------------------------------------------------------------------------------------
# L∞ robustness


@pytest.mark.parametrize("path", ["dense", "dense, chunk 7", "indexed", "indexed, searches"])
@settings(
    max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)  # one setting per run
@given(data=st.data(), seed=st.integers(0, 2**32 - 1))
def test_linf_batch_equals_the_exact_path(
    path: str, data: st.DataObject, seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """One pass over the leaves for all points gives what the closed form over every
    (point, leaf) pair gave: also with tiny chunks, and with the near leaves found by the
    tree's boxes (``verify.nearest.Indexed``, on every batch here), whose later caps are
    answered from what it found, by every row for a few points, or by searches."""
    if path == "dense, chunk 7":
        monkeypatch.setattr(verify.robustness, "_CHUNK_ELEMENTS", 7)
    if path.startswith("indexed"):
        monkeypatch.setattr(verify.robustness, "_INDEX_PAIRS", 1)
        monkeypatch.setattr(verify.robustness, "_INDEX_ROWS", 1)
        monkeypatch.setattr(verify.robustness, "_INDEX_CHUNK", 5)
    if path == "indexed, searches":
        monkeypatch.setattr(verify.nearest, "FEW", 0)
        monkeypatch.setattr(verify.nearest, "SLACK", 0.0)
    policy = data.draw(continuous_policies(max_depth=data.draw(st.integers(1, 5))))
    box = data.draw(sub_boxes(policy)) if data.draw(st.booleans()) else None
    if not meets_domain(policy, box):
        return
    rng = np.random.default_rng(seed)
    X = probes(policy, seed, count=12)
    X = X[rng.permutation(len(X))[:25]]
    j = data.draw(st.integers(0, len(policy.outputs) - 1))
    y = evaluate(policy, X)[:, j]
    y = y[np.isfinite(y)]
    mid = float(np.median(y)) if len(y) else 0.0
    spread = data.draw(st.sampled_from([0.0, 0.1, 1.0, 5.0]))
    allowed = (
        data.draw(st.sampled_from([None, mid - spread])),
        data.draw(st.sampled_from([None, mid + spread])),
    )
    features = None
    if data.draw(st.booleans()):
        features = [n for n in policy.input_names if data.draw(st.booleans())]
    try:
        want = exact_linf_batch(policy, X, j, allowed, features=features, domain=box)
    except ValueError:  # NaN reachable
        with pytest.raises(IRError, match="NaN"):
            min_perturbation_batch(policy, X, j, allowed, features=features, domain=box)
        return
    got = min_perturbation_batch(policy, X, j, allowed, features=features, domain=box)
    for g, w in zip(got, want, strict=True):
        assert bits(g.radius) == bits(w.radius), (g, w)
        assert (None if g.witness is None else [bits(v) for v in g.witness]) == (
            None if w.witness is None else [bits(v) for v in w.witness]
        ), (g, w)
        assert (g.leaf, bits(g.value), g.norm, g.method) == (
            w.leaf,
            bits(w.value),
            w.norm,
            w.method,
        )


# Doubles whose sums and differences round: gaps between them that are equal in real
# arithmetic can differ by an ulp in floats, and the other way round.
AWKWARD = [0.1, 0.2, 0.3, 0.1 + 0.2, 1 / 3, 0.7, -0.1, -0.3, -0.7, 1e-300, 5e-324, 1e15 + 0.3]
AWKWARD += [-v for v in AWKWARD] + [math.nextafter(v, math.inf) for v in AWKWARD]


@st.composite
def constant_trees(draw: st.DrawFn) -> Policy:
    """Trees whose leaves are constant (or linear with only zero coefficients) with
    thresholds among ``AWKWARD`` on 1-3 inputs, unbounded or with awkward domain ends."""
    n_in = draw(st.integers(1, 3))
    zero_terms = draw(st.booleans())
    nodes: list[object] = []

    def grow(depth: int) -> int:
        k = len(nodes)
        nodes.append(None)
        if depth < 4 and draw(st.integers(0, 9)) < 7:
            f, op = draw(st.integers(0, n_in - 1)), draw(st.sampled_from(["<=", "<"]))
            t = draw(st.sampled_from(AWKWARD))
            true, false = grow(depth + 1), grow(depth + 1)
            nodes[k] = Split(f, op, t, true, false)
        else:
            v = float(draw(st.integers(-2, 2)))
            terms = (Term(0, 0.0),) if zero_terms else ()
            nodes[k] = LinearLeaf((LinearOutput(v, terms),)) if zero_terms else ConstantLeaf((v,))
        return k

    grow(0)
    inputs = []
    for i in range(n_in):
        ends = sorted(draw(st.lists(st.sampled_from(AWKWARD), min_size=2, max_size=2)))
        bounded = draw(st.booleans())
        inputs.append(
            Input(f"x{i}", low=ends[0] if bounded else None, high=ends[1] if bounded else None)
        )
    return Policy("constant", inputs, [Output("y")], nodes)


def brute_linf(policy: Policy, x: np.ndarray, allowed: tuple) -> tuple:
    """The smallest exact L∞ distance from x to a leaf box whose value leaves the range,
    rounded up, with that box's point nearest x and the lowest such leaf: by rationals
    over every leaf (``leaf_float_boxes``, a walk of its own); (None, None, None) if none."""
    a, b = allowed
    best = None
    for leaf, fb in leaf_float_boxes(policy).items():
        w = np.clip(x, fb.lo, fb.hi)
        y = evaluate(policy, w)[0]
        if not ((a is not None and y < a) or (b is not None and y > b)):
            continue
        exact = max(abs(Fraction(float(u)) - Fraction(float(v))) for u, v in zip(w, x, strict=True))
        if exact > Fraction(DBL_MAX):
            continue  # no double is that far: unreachable in floats
        key = (float_up(exact), leaf)
        if best is None or key < best[:2]:
            best = (*key, tuple(w.tolist()))
    return (None, None, None) if best is None else best


@pytest.mark.parametrize("indexed", [False, True])
@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(policy=constant_trees(), data=st.data())
def test_linf_to_constant_leaves_is_the_nearest_box_by_rationals(
    indexed: bool, policy: Policy, data: st.DataObject, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Where no leaf's output depends on the inputs the search is the nearest box's point
    (``_nearest_boxes``), with no bisection: its radius, witness and leaf are those of a
    brute force in rationals over every leaf box, on points and thresholds whose gaps round
    (ties in floats that are not ties in reals, and the other way round), by the matrix and
    by the tree's boxes; and that path is the one taken."""
    if indexed:
        monkeypatch.setattr(verify.robustness, "_INDEX_PAIRS", 1)
        monkeypatch.setattr(verify.robustness, "_INDEX_ROWS", 1)
    taken = []
    original = verify.robustness._nearest_boxes
    monkeypatch.setattr(
        verify.robustness, "_nearest_boxes", lambda *a: taken.append(1) or original(*a)
    )
    n = len(policy.inputs)
    X = np.array(
        data.draw(
            st.lists(
                st.lists(st.sampled_from(AWKWARD), min_size=n, max_size=n), min_size=1, max_size=6
            )
        )
    )
    allowed = data.draw(st.sampled_from([(-0.5, 0.5), (None, 0.5), (-0.5, None), (-1.5, 1.5)]))
    got = min_perturbation_batch(policy, X, 0, allowed)
    for x, g in zip(X, got, strict=True):
        radius, leaf, witness = brute_linf(policy, x, allowed)
        assert (bits(g.radius), g.leaf) == (bits(radius), leaf), (x, g)
        if witness is not None:
            assert [bits(v) for v in g.witness] == [bits(v) for v in witness], (x, g)
    if any(g.radius not in (None, 0.0) for g in got):
        assert taken


@pytest.mark.parametrize("indexed", [False, True])
@pytest.mark.parametrize("right", [2.0, -2.0])
def test_linf_radii_that_tie_after_rounding_go_to_the_lower_leaf(
    indexed: bool, right: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """x's distance to leaf 1 (x <= low) rounds to the double above its distance to leaf 4
    (x >= high), yet both exact distances round up to that double: the radii tie, and the
    answer is leaf 1, the lower id, though its rounded distance is the larger; on the
    same side of the range and on opposite sides (numbers found by a search in
    rationals, checked here by ``brute_linf``)."""
    if indexed:
        monkeypatch.setattr(verify.robustness, "_INDEX_PAIRS", 1)
        monkeypatch.setattr(verify.robustness, "_INDEX_ROWS", 1)
    x, low, high = 0.16456619284649213, -2.7959447794084626, 3.125077165101447
    assert math.nextafter(high - x, math.inf) == x - low  # adjacent rounded distances
    policy = Policy(
        "tie",
        [Input("x")],
        [Output("y")],
        [
            Split(0, "<=", low, 1, 2),
            ConstantLeaf((2.0,)),
            Split(0, "<", high, 3, 4),
            ConstantLeaf((0.0,)),
            ConstantLeaf((right,)),
        ],
    )
    got = min_perturbation_batch(policy, np.array([[x]]), 0, (-0.5, 0.5))[0]
    assert (got.radius, got.leaf, got.witness) == (x - low, 1, (low,))
    assert (got.radius, got.leaf, got.witness) == brute_linf(policy, np.array([x]), (-0.5, 0.5))


# ---------------------------------------------------------------------------------------
# The reference evaluator's few-rows path


@settings(max_examples=150, deadline=None)
@given(policies(), st.integers(0, 2**32 - 1))
def test_few_rows_are_evaluated_as_in_a_large_batch(policy: Policy, seed: int) -> None:
    """Up to ``_FEW`` rows take a scalar path: bit for bit the numpy path's results (NaN
    inputs and infinities included)."""
    X = probes(policy, seed, count=40)
    X = np.concatenate(
        [
            X,
            np.full((1, X.shape[1]), np.nan),
            np.full((1, X.shape[1]), np.inf),
            np.full((1, X.shape[1]), -np.inf),
        ]
    )
    assert len(X) > _FEW
    for raw in (False, True):
        whole = evaluate(policy, X, raw=raw)
        parts = np.concatenate(
            [evaluate(policy, X[k : k + 3], raw=raw) for k in range(0, len(X), 3)]
        )
        assert same_array(np.asarray(parts), np.asarray(whole))
    assert np.array_equal(
        np.concatenate([leaf_index(policy, X[k : k + 5]) for k in range(0, len(X), 5)]),
        leaf_index(policy, X),
    )


# ---------------------------------------------------------------------------------------
# min_perturbation with scale="domain" (weighted norms)


def test_unit_scales_by_hand_equal_input_units() -> None:
    """A scale of 1 for every input is the plain norm, bit for bit, through the weighted
    code (exact products and the rational distance)."""
    from tests.verify.test_verify_robustness import ramp

    p = ramp()
    ones = {name: 1.0 for name in p.input_names}
    X = np.array([[0.0, 0.0], [0.3, -0.7], [1.5, 0.01], [-2.0, 2.0]])
    for allowed in ((None, 1.05), (-3.0, 3.0), (-0.4, 0.4)):
        a = min_perturbation_batch(p, X, "y", allowed)
        b = min_perturbation_batch(p, X, "y", allowed, scale=ones)
        for u, v in zip(a, b, strict=True):
            assert (bits(u.radius), u.witness, u.leaf, bits(u.value)) == (
                bits(v.radius),
                v.witness,
                v.leaf,
                bits(v.value),
            )
            assert (u.scale, v.scale) == ("units", "custom")


def test_domain_scale_refuses_unbounded_inputs() -> None:
    from icct.ir import ConstantLeaf, Input, Output

    p = Policy(
        "p",
        [Input("a", low=0.0, high=1.0), Input("b", low=0.0)],
        [Output("y")],
        [Split(0, "<=", 0.5, 1, 2), ConstantLeaf((0.0,)), ConstantLeaf((1.0,))],
    )
    with pytest.raises(IRError, match="'b' is unbounded above"):
        min_perturbation(p, [0.2, 0.0], "y", (None, 0.5), scale="domain")
    # only inputs that may move need a width
    res = min_perturbation(p, [0.2, 0.0], "y", (None, 0.5), scale="domain", features=["a"])
    exact = Fraction(math.nextafter(0.5, 1.0)) - Fraction(0.2)  # width 1: a fraction of 1
    assert res.witness == (math.nextafter(0.5, 1.0), 0.0) and res.scale == "domain"
    assert Fraction(res.radius) >= exact and Fraction(res.radius) - exact < Fraction(2**-54)
    with pytest.raises(IRError, match="unknown scale"):
        min_perturbation(p, [0.2, 0.0], "y", (None, 0.5), scale="metres")  # type: ignore[arg-type]


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_reachable_walks_the_doubles_as_the_interval_walk(data: st.DataObject) -> None:
    """``icct.ir.reachable`` (a walk on float bounds) finds the nodes the Interval walk of
    ``icct.ir.boxes`` finds."""
    from icct.ir import reachable
    from icct.ir.boxes import _walk

    policy = data.draw(policies())
    box = data.draw(open_boxes(policy))
    if not meets_domain(policy, box):
        return
    assert reachable(policy, box) == {i for i, _ in _walk(policy, box)}
