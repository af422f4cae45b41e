"""``from_sklearn`` against scikit-learn's own ``predict``: exact agreement on every input.

scikit-learn casts inputs to float32 and tests ``float32(x) <= threshold`` in double; the IR
compares float64 inputs against rewritten thresholds. The claim checked here: for every
non-NaN float64 input in float32 range the IR takes the same branch at every node, so it
reaches the same leaf and deploys exactly what ``predict`` returns. Inputs probe random
points, every split threshold, the float32 values around it, the float64 midpoints between
those float32 values and the doubles next to the midpoints.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.ensemble import RandomForestRegressor
from sklearn.linear_model import LinearRegression
from sklearn.tree import DecisionTreeClassifier, DecisionTreeRegressor

from icct.ir import IRError, Split, dumps, evaluate, from_sklearn, leaf_index, loads

F32_MAX = float(np.finfo(np.float32).max)
F32_TINY = float(np.finfo(np.float32).smallest_subnormal)
SETTINGS = settings(max_examples=50, deadline=None)
# scikit-learn's finiteness check sums the input and may overflow on values near 3e38.
pytestmark = pytest.mark.filterwarnings(
    "ignore:overflow encountered in reduce", "ignore:invalid value encountered in reduce"
)

# Where neighbouring float32 values are far enough apart (more than scikit-learn's
# FEATURE_THRESHOLD, 1e-7) for a split to fall exactly on their float64 midpoint.
CLUSTER_BASES = [2.0, 3.0, -3.0, 1000.0, -12345.678, 1e30, -1e30, 3e38, -3e38]
SCALES = [1.0, 0.5, -7.25, 1e-3, 1e-30, 1e-40, 1e20, 1e30]
MAGNITUDES = [1e-44, 1e-40, 1e-30, 1e-7, 1e-3, 1.0, 3.0, 1e3, 1e10, 1e30, 1e38]


def f32_step(value: float, steps: int) -> float:
    """The float32 ``steps`` float32 values away from float32(value); stepping stops
    before leaving the finite float32 range."""
    with np.errstate(over="ignore"):
        v = np.float32(value)
    toward = np.float32(np.inf if steps > 0 else -np.inf)
    for _ in range(abs(steps)):
        with np.errstate(over="ignore"):
            nxt = np.nextafter(v, toward)
        if not np.isfinite(nxt):
            break
        v = nxt
    return float(v)


def f32_bits(value: float) -> int:
    return int(np.array(value, dtype=np.float32).view(np.uint32))


# ---------------------------------------------------------------------------------------
# Data sets


@st.composite
def columns(draw: st.DrawFn, n: int) -> np.ndarray:
    """One feature column: duplicates, float32 neighbours, wide magnitudes, raw float32s."""
    kind = draw(st.sampled_from(["grid", "cluster", "wide", "float32", "float64"]))
    if kind == "grid":
        ints = draw(st.lists(st.integers(-3, 3), min_size=n, max_size=n))
        return np.array(ints, dtype=np.float64) * draw(st.sampled_from(SCALES))
    if kind == "cluster":
        base = draw(st.sampled_from(CLUSTER_BASES))
        steps = draw(st.lists(st.integers(-3, 3), min_size=n, max_size=n))
        return np.array([f32_step(base, k) for k in steps])
    if kind == "wide":
        mags = draw(st.lists(st.sampled_from(MAGNITUDES), min_size=n, max_size=n))
        signs = draw(st.lists(st.sampled_from([-1.0, 1.0]), min_size=n, max_size=n))
        mant = draw(st.lists(st.sampled_from([1.0, 1.5, 2.5, 7.0]), min_size=n, max_size=n))
        return np.clip(np.array(mags) * np.array(signs) * np.array(mant), -F32_MAX, F32_MAX)
    if kind == "float32":
        element = st.floats(width=32, allow_nan=False, allow_infinity=False)
        return np.array(draw(st.lists(element, min_size=n, max_size=n)), dtype=np.float64)
    element = st.floats(-1e30, 1e30, allow_nan=False)
    return np.array(draw(st.lists(element, min_size=n, max_size=n)))


@st.composite
def datasets(draw: st.DrawFn) -> tuple[np.ndarray, int]:
    """(X, seed): 2-80 samples, 1-6 features, and a seed for the probe generator."""
    n = draw(st.integers(2, 80))
    d = draw(st.integers(1, 6))
    X = np.column_stack([draw(columns(n)) for _ in range(d)])
    return X, draw(st.integers(0, 2**32 - 1))


def tree_params(draw: st.DrawFn) -> dict[str, object]:
    return {
        "max_depth": draw(st.sampled_from([None, None, 1, 2, 3, 5, 8])),
        "max_leaf_nodes": draw(st.sampled_from([None, None, 2, 3, 5, 9, 17])),
        "splitter": draw(st.sampled_from(["best", "best", "random"])),
        "min_samples_leaf": draw(st.sampled_from([1, 1, 2, 3])),
        "max_features": draw(st.sampled_from([None, None, 1, 0.5])),
        "random_state": draw(st.integers(0, 2**16)),
    }


@st.composite
def fitted_regressors(draw: st.DrawFn) -> tuple[DecisionTreeRegressor, np.ndarray, int]:
    X, seed = draw(datasets())
    n_outputs = draw(st.sampled_from([1, 3]))
    values = st.floats(-1e6, 1e6, allow_nan=False) | st.sampled_from([0.0, 1.0, -2.5])
    y = np.array(
        draw(st.lists(values, min_size=len(X) * n_outputs, max_size=len(X) * n_outputs))
    ).reshape(len(X), n_outputs)
    criterion = draw(st.sampled_from(["squared_error", "absolute_error"]))
    est = DecisionTreeRegressor(criterion=criterion, **tree_params(draw))
    est.fit(X, y[:, 0] if n_outputs == 1 else y)
    return est, X, seed


@st.composite
def fitted_classifiers(draw: st.DrawFn) -> tuple[DecisionTreeClassifier, np.ndarray, int]:
    X, seed = draw(datasets())
    k = draw(st.integers(2, min(5, len(X))))
    # Text labels sort differently from their numeric reading: actions follow classes_.
    pool = draw(st.sampled_from([[-5, 0, 3, 10, 42], ["b", "a", "ccc", "10", "9"]]))
    codes = draw(st.lists(st.integers(0, k - 1), min_size=len(X), max_size=len(X)))
    codes[:k] = range(k)  # every class occurs
    y = np.array([pool[c] for c in codes])
    criterion = draw(st.sampled_from(["gini", "entropy", "log_loss"]))
    est = DecisionTreeClassifier(criterion=criterion, **tree_params(draw))
    est.fit(X, y)
    return est, X, seed


# ---------------------------------------------------------------------------------------
# Probe inputs


def random_rows(rng: np.random.Generator, X: np.ndarray, count: int) -> np.ndarray:
    """Inputs in float32 range: training values, their float32 neighbours, uniform values
    between the column extremes, random float32 bit patterns, log-uniform wide values."""
    d = X.shape[1]
    out = np.empty((count, d))
    for j in range(d):
        col = X[:, j]
        picks = col[rng.integers(0, len(col), count)]
        with np.errstate(over="ignore"):
            nudged = np.nextafter(
                picks.astype(np.float32),
                np.where(rng.random(count) < 0.5, -np.inf, np.inf).astype(np.float32),
            ).astype(np.float64)
        lo, hi = float(col.min()), float(col.max())
        uniform = lo + rng.random(count) * (hi - lo)
        bits = rng.integers(0, 2**32, count, dtype=np.uint64).astype(np.uint32)
        with np.errstate(invalid="ignore"):
            raw = bits.view(np.float32).astype(np.float64)
        raw[~np.isfinite(raw)] = 0.0
        wide = rng.choice([-1.0, 1.0], count) * 10.0 ** rng.uniform(-45, 38.5, count)
        choice = rng.integers(0, 5, count)
        out[:, j] = np.choose(choice, [picks, nudged, uniform, raw, wide])
    return np.clip(out, -F32_MAX, F32_MAX)


def threshold_values(t: float) -> list[float]:
    """t, its float64 neighbours, the float32 values around t, the float64 midpoints of
    consecutive ones and the doubles next to each midpoint; all within float32 range."""
    ladder = sorted({f32_step(t, k) for k in range(-3, 4)})
    values = {t, math.nextafter(t, -math.inf), math.nextafter(t, math.inf), *ladder}
    for a, b in itertools.pairwise(ladder):
        mid = (a + b) / 2.0  # exact: two float32 values sum exactly in float64
        values |= {mid, math.nextafter(mid, -math.inf), math.nextafter(mid, math.inf)}
    return sorted(v for v in values if abs(v) <= F32_MAX)


def split_nodes(est: DecisionTreeRegressor | DecisionTreeClassifier) -> list[int]:
    return [int(k) for k in np.flatnonzero(est.tree_.children_left != -1)]


def threshold_rows(
    est: DecisionTreeRegressor | DecisionTreeClassifier, X: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """For every split: rows whose split feature takes each of ``threshold_values``; the
    other coordinates come from training rows that reach the node, and from random rows."""
    tree = est.tree_
    reach = est.decision_path(X).toarray().astype(bool)
    blocks = []
    for k in split_nodes(est):
        here = X[reach[:, k]]  # empty only if the thresholds were overwritten
        base = random_rows(rng, X, 2)
        if len(here):
            base = np.vstack([here[rng.integers(0, len(here), 3)], base])
        for v in threshold_values(float(tree.threshold[k])):
            rows = base.copy()
            rows[:, tree.feature[k]] = v
            blocks.append(rows)
    return np.vstack(blocks) if blocks else np.empty((0, X.shape[1]))


# ---------------------------------------------------------------------------------------
# Checks


def first_difference(a: np.ndarray, b: np.ndarray) -> int:
    differ = a != b
    if differ.ndim > 1:
        differ = differ.any(axis=1)
    return int(np.flatnonzero(differ)[0])


def same_partition(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two leaf labellings of the same rows are a relabelling of each other."""
    pairs = set(zip(a.tolist(), b.tolist(), strict=True))
    return len(pairs) == len(set(a.tolist())) == len(set(b.tolist()))


def assert_agrees(
    est: DecisionTreeRegressor | DecisionTreeClassifier, policy: object, X: np.ndarray, what: str
) -> None:
    """The IR deploys exactly ``est.predict`` on every row of X and reaches the same leaf."""
    if len(X) == 0:
        return
    expected = est.predict(X)
    got = evaluate(policy, X)
    if isinstance(est, DecisionTreeClassifier):
        assert got.shape == (len(X),), what
        assert policy.actions == tuple(str(c) for c in est.classes_)
        labels = np.asarray(policy.actions)[got]
        assert np.array_equal(labels, np.array([str(v) for v in expected])), what
        got = est.classes_[got]
    else:
        expected = expected.reshape(len(X), -1)
        assert got.shape == expected.shape, what
    if not np.array_equal(got, expected):
        i = first_difference(got, expected)
        pytest.fail(
            f"{what}: row {i} x={X[i].tolist()!r} float32(x)="
            f"{X[i].astype(np.float32).tolist()!r}: IR {got[i]!r}, sklearn {expected[i]!r}"
        )
    assert same_partition(leaf_index(policy, X), est.apply(X)), f"{what}: different leaves"


def assert_node_decisions(
    est: DecisionTreeRegressor | DecisionTreeClassifier, policy: object
) -> None:
    """Node by node: the IR split decides ``float32(v) <= threshold`` for every probe v."""
    tree = est.tree_
    for k in split_nodes(est):
        split = policy.nodes[k]
        assert isinstance(split, Split) and split.feature == tree.feature[k]
        t = float(tree.threshold[k])
        for v in threshold_values(t):
            ir_true = v <= split.threshold if split.op == "<=" else v < split.threshold
            sk_true = float(np.float32(v)) <= t
            assert ir_true == sk_true, (k, t, v, split)
            child = split.true if ir_true else split.false
            assert child == (tree.children_left[k] if sk_true else tree.children_right[k])


def cross_check(
    est: DecisionTreeRegressor | DecisionTreeClassifier, X: np.ndarray, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    policy = from_sklearn(est)
    assert len(policy.inputs) == X.shape[1]
    assert_agrees(est, policy, X, "training rows")
    assert_agrees(est, policy, random_rows(rng, X, 300), "random rows")
    assert_agrees(est, policy, threshold_rows(est, X, rng), "threshold rows")
    assert_node_decisions(est, policy)
    # The file form reads back bit-identical, so the reloaded policy decides the same.
    again = loads(dumps(policy))
    probe = random_rows(rng, X, 50)
    assert np.array_equal(evaluate(again, probe), evaluate(policy, probe))


@SETTINGS
@given(fitted_regressors())
def test_regressor_matches_predict(case: tuple[DecisionTreeRegressor, np.ndarray, int]) -> None:
    cross_check(*case)


@SETTINGS
@given(fitted_classifiers())
def test_classifier_matches_predict(case: tuple[DecisionTreeClassifier, np.ndarray, int]) -> None:
    cross_check(*case)


any_threshold = (
    st.floats(-1e300, 1e300, allow_nan=False)
    | st.floats(width=32, allow_nan=False, allow_infinity=False)
    | st.sampled_from(
        [
            0.0,
            -0.0,
            F32_TINY,
            -F32_TINY,
            F32_TINY / 2,
            F32_MAX,
            -F32_MAX,
            3.4028235677973366e38,
            2.0**128,
            -(2.0**128),
        ]
    )
    | st.tuples(
        st.floats(width=32, allow_nan=False, allow_infinity=False), st.sampled_from([1, -1])
    ).map(lambda p: (p[0] + f32_step(p[0], p[1])) / 2.0)
)


@SETTINGS
@given(fitted_regressors(), st.data())
def test_arbitrary_thresholds_match_predict(
    case: tuple[DecisionTreeRegressor, np.ndarray, int], data: st.DataObject
) -> None:
    """Thresholds scikit-learn itself would not pick (subnormal midpoints, float32 values,
    beyond float32 range) are still imported exactly: overwrite them in the fitted tree."""
    est, X, seed = case
    thresholds = est.tree_.threshold  # a writable view of the tree's nodes
    for k in split_nodes(est):
        thresholds[k] = data.draw(any_threshold)
    cross_check(est, X, seed)


# ---------------------------------------------------------------------------------------
# The tie rule, against float32 rounding computed directly


def one_split_tree(threshold: float) -> DecisionTreeRegressor:
    """A fitted one-split regressor (left leaf 0, right leaf 1) with the given threshold."""
    est = DecisionTreeRegressor().fit(np.array([[0.0], [1.0]]), np.array([0.0, 1.0]))
    est.tree_.threshold[0] = threshold
    return est


# (f, g): consecutive float32 values; whether f's significand is even, which decides where
# their float64 midpoint rounds (round-half-to-even).
PAIRS = [
    (2.0, f32_step(2.0, 1), True),
    (f32_step(2.0, 1), f32_step(2.0, 2), False),
    (f32_step(1.0, -1), 1.0, False),  # binade boundary: 1 - 2**-24 and 1
    (1.0, f32_step(1.0, 1), True),
    (-3.0, f32_step(-3.0, 1), True),
    (f32_step(-3.0, -1), -3.0, False),
    (f32_step(1e30, 0), f32_step(1e30, 1), f32_bits(1e30) % 2 == 0),
    (0.0, F32_TINY, True),
    (-F32_TINY, -0.0, False),
    (F32_TINY, 2 * F32_TINY, False),
    (2 * F32_TINY, 3 * F32_TINY, True),
    (f32_step(F32_MAX, -1), F32_MAX, True),
    (-F32_MAX, f32_step(-F32_MAX, 1), False),
]


@pytest.mark.parametrize(("f", "g", "f_even"), PAIRS)
def test_tie_rule_at_float32_midpoints(f: float, g: float, f_even: bool) -> None:
    assert np.nextafter(np.float32(f), np.float32(np.inf)) == np.float32(g)
    assert (f32_bits(f) % 2 == 0) == f_even
    mid = (f + g) / 2.0
    assert f < mid < g and float(np.float32(mid)) == (f if f_even else g)
    below, above = math.nextafter(mid, -math.inf), math.nextafter(mid, math.inf)
    for t in (mid, below, above, f, g, math.nextafter(f, -math.inf), math.nextafter(g, math.inf)):
        est = one_split_tree(t)
        policy = from_sklearn(est)
        xs = {f, g, mid, below, above, t, math.nextafter(t, -math.inf), math.nextafter(t, math.inf)}
        xs = np.array(sorted(x for x in xs if abs(x) <= F32_MAX))
        oracle = np.array([float(np.float32(x)) <= t for x in xs])  # True: left leaf (0.0)
        assert np.array_equal(est.predict(xs[:, None]) == 0.0, oracle), t
        assert np.array_equal(evaluate(policy, xs[:, None])[:, 0] == 0.0, oracle), (t, xs)
    # The midpoint itself with t = mid: left exactly when it rounds down to f.
    assert (evaluate(from_sklearn(one_split_tree(mid)), [mid])[0] == 0.0) == f_even


@pytest.mark.parametrize(
    ("t", "x", "left"),
    [
        # t = midpoint of 2 (even) and 2 + 2**-22: the midpoint rounds to 2, so goes left.
        (2.0 + 2.0**-23, 2.0 + 2.0**-23, True),
        (2.0 + 2.0**-23, math.nextafter(2.0 + 2.0**-23, math.inf), False),
        # t = midpoint of 2 + 2**-22 (odd) and 2 + 2**-21: the midpoint rounds up, right.
        (2.0 + 3 * 2.0**-23, 2.0 + 3 * 2.0**-23, False),
        (2.0 + 3 * 2.0**-23, math.nextafter(2.0 + 3 * 2.0**-23, -math.inf), True),
        # t just below the float32 value 3 (even): everything rounding to 3 goes right,
        # the midpoint below 3 included; the doubles below that midpoint go left.
        (math.nextafter(3.0, 0.0), 3.0, False),
        (math.nextafter(3.0, 0.0), 3.0 - 2.0**-23, False),
        (math.nextafter(3.0, 0.0), math.nextafter(3.0 - 2.0**-23, 0.0), True),
        # t just above the float32 value 3 - 2**-22: a double above t still goes left
        # when it rounds down to 3 - 2**-22.
        (math.nextafter(3.0 - 2.0**-22, 4.0), 3.0 - 2.0**-22 + 2.0**-24, True),
        (math.nextafter(3.0 - 2.0**-22, 4.0), 3.0 - 2.0**-22, True),
        # Subnormal float32: half the smallest subnormal rounds to 0 (even), goes left of 0.
        (0.0, F32_TINY / 2, True),
        (0.0, math.nextafter(F32_TINY / 2, 1.0), False),
        (-0.0, 0.0, True),
        # float32 range end: thresholds beyond it send every finite float32 input left.
        (1e300, F32_MAX, True),
        (-1e300, -F32_MAX, False),
    ],
)
def test_tie_rule_examples(t: float, x: float, left: bool) -> None:
    # The oracle, computed directly. (float(...) first: numpy compares a float32 with a
    # Python float in float32, which would round t too.)
    assert (float(np.float32(x)) <= t) == left
    est = one_split_tree(t)
    assert (est.predict([[x]])[0] == 0.0) == left
    assert (evaluate(from_sklearn(est), [x])[0] == 0.0) == left


def test_constant_target_is_one_leaf() -> None:
    X = np.arange(12.0).reshape(6, 2)
    est = DecisionTreeRegressor().fit(X, np.full(6, 2.5))
    policy = from_sklearn(est)
    assert len(policy.nodes) == 1
    assert np.array_equal(evaluate(policy, X)[:, 0], est.predict(X))


# ---------------------------------------------------------------------------------------
# Names, domain, units, errors


def small_regressor(n_outputs: int = 1) -> DecisionTreeRegressor:
    rng = np.random.default_rng(0)
    X = rng.normal(size=(40, 3))
    y = X[:, :n_outputs] * 2.0 + 1.0
    return DecisionTreeRegressor(max_depth=3).fit(X, y[:, 0] if n_outputs == 1 else y)


def small_classifier(labels: Iterable[object] = ("stop", "go", "wait")) -> DecisionTreeClassifier:
    labels = list(labels)
    rng = np.random.default_rng(1)
    X = rng.normal(size=(60, 2))
    y = np.array([labels[i % len(labels)] for i in range(60)])
    return DecisionTreeClassifier(max_depth=4, random_state=0).fit(X, y)


def test_default_names() -> None:
    policy = from_sklearn(small_regressor(3))
    assert policy.input_names == ("x0", "x1", "x2")
    assert policy.output_names == ("y0", "y1", "y2")
    assert policy.actions is None
    assert policy.name == "DecisionTreeRegressor"
    est = small_classifier([10, 2, -1])
    assert from_sklearn(est).actions == ("-1", "2", "10")  # the order of classes_


def test_names_domain_units_applied() -> None:
    est = small_regressor(3)
    policy = from_sklearn(
        est,
        ["gap", "speed", "lane"],
        output_names=["accel", "steer", "brake"],
        domain={"gap": (0.0, 100.0), "speed": (None, 30.0)},
        units={"gap": "m", "speed": "m/s", "accel": "m/s^2"},
        name="driver",
    )
    assert policy.name == "driver"
    assert policy.input_names == ("gap", "speed", "lane")
    assert policy.output_names == ("accel", "steer", "brake")
    assert [(i.low, i.high) for i in policy.inputs] == [(0.0, 100.0), (None, 30.0), (None, None)]
    assert [i.unit for i in policy.inputs] == ["m", "m/s", ""]
    assert [o.unit for o in policy.outputs] == ["m/s^2", "", ""]
    X = np.random.default_rng(2).normal(size=(200, 3)) * 3
    assert np.array_equal(evaluate(policy, X), est.predict(X))

    clf = small_classifier()
    named = from_sklearn(clf, ["a", "b"], action_names=["GO", "STOP", "WAIT"])
    assert named.actions == ("GO", "STOP", "WAIT")  # classes_ is sorted: go, stop, wait
    assert named.outputs == ()
    X2 = X[:, :2]
    assert np.array_equal(clf.classes_[evaluate(named, X2)], clf.predict(X2))


def test_feature_names_in_are_the_default() -> None:
    est = small_regressor()
    est.feature_names_in_ = np.array(["p", "q", "r"], dtype=object)  # as set by a DataFrame fit
    assert from_sklearn(est).input_names == ("p", "q", "r")
    assert from_sklearn(est, ["a", "b", "c"]).input_names == ("a", "b", "c")


@pytest.mark.parametrize(
    "kwargs",
    [
        {"feature_names": ["a", "b"]},
        {"feature_names": ["a", "b", "c", "d"]},
        {"output_names": ["u", "v"]},
        {"domain": {"nope": (0.0, 1.0)}},
        {"domain": {"x0": (1.0, 0.0)}},
        {"feature_names": ["a", "a", "b"]},
        {"feature_names": ["a", "", "b"]},
        {"action_names": ["a", "b"]},
        {"units": {"nope": "m"}},
    ],
)
def test_bad_regressor_arguments_raise_irerror(kwargs: dict[str, object]) -> None:
    with pytest.raises(IRError):
        from_sklearn(small_regressor(3), **kwargs)


@pytest.mark.parametrize("names", [[], ["a"], ["a", "b", "c", "d"], ["a", "a", "b"]])
def test_bad_action_names_raise_irerror(names: list[str]) -> None:
    with pytest.raises(IRError):
        from_sklearn(small_classifier(), action_names=names)


def test_output_names_on_a_classifier_raise_irerror() -> None:
    with pytest.raises(IRError, match="output_names"):
        from_sklearn(small_classifier(), output_names=["y"])


def test_tree_fitted_with_missing_values_imports_and_agrees() -> None:
    """A split that only separates NaN is stored with threshold +inf by scikit-learn."""
    rng = np.random.default_rng(3)
    X = rng.normal(size=(200, 2))
    X[rng.random(200) < 0.3, 0] = np.nan
    y = np.where(np.isnan(X[:, 0]), 5.0, X[:, 1])
    est = DecisionTreeRegressor(max_depth=4, random_state=0).fit(X, y)
    assert np.isinf(est.tree_.threshold).any()
    policy = from_sklearn(est)
    Q = rng.normal(size=(2000, 2)) * 3
    np.testing.assert_array_equal(evaluate(policy, Q)[:, 0], est.predict(Q))


@pytest.mark.parametrize(
    "estimator",
    [
        LinearRegression().fit([[0.0], [1.0]], [0.0, 1.0]),
        RandomForestRegressor(n_estimators=2).fit([[0.0], [1.0]], [0.0, 1.0]),
        "not an estimator",
        None,
        DecisionTreeRegressor(),
        DecisionTreeClassifier(),
        DecisionTreeClassifier().fit([[0.0], [1.0]], [[0, 1], [1, 0]]),  # multi-output
    ],
    ids=["linear", "forest", "str", "none", "unfitted-reg", "unfitted-clf", "multi-clf"],
)
def test_unsupported_estimators_raise_irerror(estimator: object) -> None:
    with pytest.raises(IRError):
        from_sklearn(estimator)
