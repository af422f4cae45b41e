"""The reference evaluator against an independent scalar oracle written from docs/ir.md."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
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
    evaluate_in_leaves,
    in_domain,
    leaf_index,
    path,
)
from tests.support.strategies import policies, probes


def oracle(policy: Policy, x: list[float]) -> tuple[int, list[float] | int, list[float]]:
    """(leaf id, deployed result, raw leaf values or probs), one float at a time."""
    i = 0
    node = policy.nodes[0]
    while isinstance(node, Split):
        v = x[node.feature]
        holds = v <= node.threshold if node.op == "<=" else v < node.threshold
        i = node.true if holds else node.false
        node = policy.nodes[i]
    if isinstance(node, CategoricalLeaf):
        best = max(range(len(node.probs)), key=lambda k: (node.probs[k], -k))
        return i, best, list(node.probs)
    if isinstance(node, ConstantLeaf):
        raw = list(node.values)
    else:
        raw = []
        for out in node.outputs:
            u = out.bias
            for term in out.terms:
                u = u + term.coef * x[term.feature]
            raw.append(u)
    deployed = []
    for u, out in zip(raw, policy.outputs, strict=True):
        t = out.transform
        if t.kind == "identity" or math.isnan(u):
            y = u
        elif t.kind == "clip":
            y = t.low if u < t.low else (t.high if u > t.high else u)
        else:
            y = t.low + (0.5 * (math.tanh(u) + 1.0)) * (t.high - t.low)
        deployed.append(y)
    return i, deployed, raw


@settings(max_examples=120, deadline=None)
@given(policies(), st.integers(0, 2**32 - 1))
def test_batch_evaluator_matches_scalar_oracle(policy: Policy, seed: int) -> None:
    X = probes(policy, seed, count=60)
    X = np.concatenate([X, np.full((1, X.shape[1]), np.nan)])
    leaves = leaf_index(policy, X)
    results = evaluate(policy, X)
    raws = evaluate(policy, X, raw=True)
    for row, leaf, result, raw in zip(X, leaves, results, raws, strict=True):
        want_leaf, want, want_raw = oracle(policy, list(row))
        assert leaf == want_leaf
        assert path(policy, row)[-1] == want_leaf
        if policy.is_discrete:
            assert result == want
            assert list(raw) == want_raw
        else:
            # Same operations in the same order: bit-identical before the transform.
            np.testing.assert_array_equal(raw, want_raw)
            # The same operations in the same order, tanh included: bit-identical.
            np.testing.assert_array_equal(result, want)
    # Told the leaf, evaluate_in_leaves computes what routing to it gives, bit for bit.
    np.testing.assert_array_equal(evaluate_in_leaves(policy, X, leaves), results)
    np.testing.assert_array_equal(evaluate_in_leaves(policy, X, leaves, raw=True), raws)


@settings(max_examples=40, deadline=None)
@given(policies(), st.integers(0, 2**32 - 1))
def test_single_input_equals_its_row_in_a_batch(policy: Policy, seed: int) -> None:
    X = probes(policy, seed, count=10)
    batch = evaluate(policy, X)
    for k in range(min(len(X), 15)):
        single = evaluate(policy, X[k])
        if policy.is_discrete:
            assert isinstance(single, int) and single == batch[k]
        else:
            np.testing.assert_array_equal(single, batch[k])
        assert leaf_index(policy, X[k]) == leaf_index(policy, X)[k]


def _stump(op: str, threshold: float) -> Policy:
    return Policy(
        "stump",
        [Input("x", low=-1.0, high=1.0)],
        [Output("y")],
        [Split(0, op, threshold, 1, 2), ConstantLeaf([1.0]), ConstantLeaf([2.0])],
    )


def test_split_operators_at_the_threshold() -> None:
    t = 0.1
    below, above = math.nextafter(t, -1), math.nextafter(t, 1)
    le, lt = _stump("<=", t), _stump("<", t)
    assert list(evaluate(le, [[below], [t], [above]])[:, 0]) == [1.0, 1.0, 2.0]
    assert list(evaluate(lt, [[below], [t], [above]])[:, 0]) == [1.0, 2.0, 2.0]


def test_nan_goes_to_the_false_child_and_infinities_compare_as_numbers() -> None:
    for op in ("<=", "<"):
        p = _stump(op, 0.0)
        assert list(evaluate(p, [[math.nan], [-math.inf], [math.inf]])[:, 0]) == [2.0, 1.0, 2.0]


def test_negative_zero_threshold_is_zero() -> None:
    p = _stump("<=", -0.0)
    assert list(evaluate(p, [[0.0], [-0.0], [5e-324]])[:, 0]) == [1.0, 1.0, 2.0]


def test_clip_keeps_the_sign_of_a_zero_equal_to_a_bound() -> None:
    for low, u in ((0.0, -0.0), (-0.0, 0.0)):
        p = Policy(
            "c",
            [Input("x")],
            [Output("y", transform=Transform("clip", low, 1.0))],
            [ConstantLeaf([u])],
        )
        assert str(evaluate(p, [0.0])[0]) == str(u)


def test_tanh_is_the_c_library_tanh() -> None:
    p = Policy(
        "t",
        [Input("x")],
        [Output("y", transform=Transform("tanh_affine", -1.0, 1.0))],
        [LinearLeaf([LinearOutput(0.0, [Term(0, 1.0)])])],
    )
    us = np.linspace(-20, 20, 4001)
    want = [-1.0 + (0.5 * (math.tanh(u) + 1.0)) * 2.0 for u in us]
    np.testing.assert_array_equal(evaluate(p, us.reshape(-1, 1))[:, 0], want)


def test_transforms_are_applied_last() -> None:
    clip = Policy(
        "c",
        [Input("x")],
        [Output("y", transform=Transform("clip", -1.0, 0.5))],
        [LinearLeaf([LinearOutput(0.0, [Term(0, 1.0)])])],
    )
    assert list(evaluate(clip, [[-3.0], [0.25], [7.0], [math.nan]])[:, 0][:3]) == [-1.0, 0.25, 0.5]
    assert math.isnan(evaluate(clip, [math.nan])[0])
    tanh = Policy(
        "t",
        [Input("x")],
        [Output("y", transform=Transform("tanh_affine", -3.0, 1.0))],
        [LinearLeaf([LinearOutput(0.0, [Term(0, 1.0)])])],
    )
    y = evaluate(tanh, [[0.0], [50.0], [-50.0], [0.7]])[:, 0]
    assert y[0] == -1.0 and y[1] == 1.0 and y[2] == -3.0
    assert y[3] == pytest.approx(-3.0 + 2.0 * (math.tanh(0.7) + 1.0), rel=1e-15)
    np.testing.assert_array_equal(evaluate(tanh, [[0.7]], raw=True), [[0.7]])


def test_linear_leaf_sums_terms_left_to_right() -> None:
    # (1e16 + 1) + -1e16 is 0 in float64; summed the other way round it would be 1.
    leaf = LinearLeaf([LinearOutput(1e16, [Term(0, 1.0), Term(1, -1.0)])])
    p = Policy("order", [Input("a"), Input("b")], [Output("y")], [leaf])
    assert evaluate(p, [1.0, 1e16])[0] == (1e16 + 1.0) - 1e16
    swapped = LinearLeaf([LinearOutput(1e16, [Term(1, -1.0), Term(0, 1.0)])])
    q = Policy("order", [Input("a"), Input("b")], [Output("y")], [swapped])
    assert evaluate(q, [1.0, 1e16])[0] == (1e16 - 1e16) + 1.0


def test_argmax_ties_pick_the_lowest_action() -> None:
    p = Policy(
        "d", [Input("x")], [], [CategoricalLeaf([0.25, 0.375, 0.375])], actions=["a", "b", "c"]
    )
    assert evaluate(p, [0.0]) == 1
    np.testing.assert_array_equal(evaluate(p, [0.0], raw=True), [0.25, 0.375, 0.375])


def test_in_domain_is_closed_and_rejects_non_finite() -> None:
    p = Policy(
        "d", [Input("x", low=0.0, high=1.0), Input("u")], [Output("y")], [ConstantLeaf([0.0])]
    )
    got = in_domain(p, [[0.0, 5.0], [1.0, -5.0], [1.5, 0.0], [0.5, math.inf], [math.nan, 0.0]])
    assert list(got) == [True, True, False, False, False]


def test_large_batches_are_chunked_consistently() -> None:
    p = _stump("<", 0.0)
    X = np.linspace(-1, 1, 70001).reshape(-1, 1)
    np.testing.assert_array_equal(evaluate(p, X)[:, 0], np.where(X[:, 0] < 0, 1.0, 2.0))


@pytest.mark.parametrize(
    "bad",
    [
        [1.0, 2.0],
        [[1.0, 2.0]],
        "x",
        [["a"]],
        np.zeros((2, 2, 1)),
        ["0.5"],
        [None],
        [10**400],
        np.array([1j]),
    ],
)
def test_wrong_shapes_and_types_raise_irerror(bad: object) -> None:
    with pytest.raises(IRError):
        evaluate(_stump("<=", 0.0), bad)


def test_evaluate_in_leaves_needs_a_leaf_per_row() -> None:
    policy = _stump("<=", 0.0)
    with pytest.raises(IRError, match="one leaf node id per row"):
        evaluate_in_leaves(policy, [[0.5], [0.2]], [1])
    with pytest.raises(IRError, match="one leaf node id per row"):
        evaluate_in_leaves(policy, [[0.5]], [0])  # node 0 is a split
    # the leaf decides, not the input: 0.5 routes to leaf 2, computed here by leaf 1
    assert evaluate_in_leaves(policy, [[0.5]], [1])[0, 0] == 1.0


def test_path_is_root_to_leaf() -> None:
    p = Policy(
        "p",
        [Input("x")],
        [Output("y")],
        [
            Split(0, "<=", 0.0, 1, 2),
            ConstantLeaf([1.0]),
            Split(0, "<", 1.0, 3, 4),
            ConstantLeaf([2.0]),
            ConstantLeaf([3.0]),
        ],
    )
    assert path(p, [0.0]) == [0, 1]
    assert path(p, [0.5]) == [0, 2, 3]
    assert path(p, [1.0]) == [0, 2, 4]
    with pytest.raises(IRError):
        path(p, [[0.0], [1.0]])
