"""prune, specialize, simplify and stats compute what they claim, on random trees."""

from __future__ import annotations

import math
from fractions import Fraction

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
    dumps,
    evaluate,
    in_domain,
    leaf_boxes,
    loads,
    node_boxes,
    prune,
    simplify,
    specialize,
    stats,
)
from tests.support.strategies import policies, probes


def _same(a: Policy, b: Policy, X: np.ndarray) -> None:
    np.testing.assert_array_equal(evaluate(a, X), evaluate(b, X))


def _no_decided_split(policy: Policy) -> None:
    boxes = node_boxes(policy)
    for i, node in enumerate(policy.nodes):
        assert i in boxes, f"node {i} is unreachable"
        if isinstance(node, Split):
            assert node.true in boxes and node.false in boxes


@settings(max_examples=150, deadline=None)
@given(policies(), st.integers(0, 2**32 - 1))
def test_prune_keeps_the_function_on_the_domain(policy: Policy, seed: int) -> None:
    pruned = prune(policy)
    X = probes(policy, seed)
    X = X[in_domain(policy, X)]
    _same(policy, pruned, X)
    _no_decided_split(pruned)
    assert stats(pruned).leaves == len(leaf_boxes(policy))
    assert prune(pruned) == pruned
    assert pruned.inputs == policy.inputs


@settings(max_examples=100, deadline=None)
@given(policies(), st.integers(0, 2**32 - 1), st.data())
def test_prune_with_a_given_domain_declares_it(policy: Policy, seed: int, data) -> None:
    inp = policy.inputs[0]
    lo = data.draw(st.sampled_from([-1.0, 0.0, 0.25]))
    lo = lo if inp.low is None else max(lo, inp.low)
    hi = lo + data.draw(st.sampled_from([0.0, 0.5, 2.0]))
    if inp.high is not None and hi > inp.high:
        return
    pruned = prune(policy, {inp.name: (lo, hi)})
    assert (pruned.inputs[0].low, pruned.inputs[0].high) == (lo, hi)
    X = probes(pruned, seed)
    X = X[in_domain(pruned, X)]
    _same(policy, pruned, X)
    _no_decided_split(pruned)


@settings(max_examples=150, deadline=None)
@given(policies(), st.integers(0, 2**32 - 1), st.data())
def test_specialize_equals_evaluating_with_the_fixed_values(
    policy: Policy, seed: int, data
) -> None:
    rng = np.random.default_rng(seed)
    names = data.draw(st.lists(st.sampled_from(policy.input_names), unique=True, min_size=1))
    X = probes(policy, seed)
    X = X[in_domain(policy, X)]
    if len(X) == 0:
        return
    row = X[rng.integers(len(X))]
    fixed = {}
    for n in names:
        i = policy.input_index(n)
        at_thresholds = [
            node.threshold for node in policy.nodes if isinstance(node, Split) and node.feature == i
        ]
        candidates = [v for v in at_thresholds if in_domain(policy, _with(row, i, v))]
        fixed[n] = data.draw(st.sampled_from([float(row[i]), *candidates]))
    spec = specialize(policy, fixed)
    fixed_idx = {policy.input_index(n) for n in fixed}
    keep = [i for i, n in enumerate(policy.input_names) if n not in fixed]
    assert spec.input_names == tuple(policy.input_names[i] for i in keep)
    full = X.copy()
    for n, v in fixed.items():
        full[:, policy.input_index(n)] = v
    want, got = evaluate(policy, full), evaluate(spec, full[:, keep])
    leading = all(
        all(t.feature in fixed_idx for t in o.terms[:k])
        for node in policy.nodes
        if isinstance(node, LinearLeaf)
        for o in node.outputs
        for k in [sum(t.feature in fixed_idx for t in o.terms)]
    )
    if policy.is_discrete or leading:
        # Nothing to reassociate: every fixed term comes before the free ones.
        np.testing.assert_array_equal(got, want)
    else:
        # Folding reassociates float64 sums; routing is exact, values within rounding.
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(
            evaluate(spec, full[:, keep], raw=True),
            evaluate(policy, full, raw=True),
            rtol=1e-12,
            atol=1e-11,
        )
    for node in spec.nodes:
        if isinstance(node, Split):
            assert 0 <= node.feature < len(keep)
    assert dict(spec.metadata["specialized"]) == fixed


def test_specialize_folds_leading_terms_as_the_evaluator_and_later_ones_exactly() -> None:
    w = 1.0000000000000002
    leading = LinearLeaf([LinearOutput(0.1, [Term(0, 0.3), Term(1, 1.0)])])
    p = Policy("p", [Input("w"), Input("x")], [Output("y")], [leading])
    (out,) = specialize(p, {"w": w}).nodes[0].outputs
    assert out.bias == 0.1 + 0.3 * w and out.terms == (Term(0, 1.0),)
    later = LinearLeaf([LinearOutput(0.1, [Term(1, 1.0), Term(0, 0.3)])])
    q = Policy("q", [Input("w"), Input("x")], [Output("y")], [later])
    (out,) = specialize(q, {"w": w}).nodes[0].outputs
    assert out.bias == float(Fraction(0.1) + Fraction(0.3) * Fraction(w))
    assert out.bias != 0.1 + 0.3 * w  # the two rules really differ here


def test_specialize_keeps_the_sign_of_zero() -> None:
    leaf = LinearLeaf([LinearOutput(-0.0, [Term(0, -1.0)])])
    p = Policy("p", [Input("w")], [Output("y")], [leaf])
    assert (
        str(evaluate(specialize(p, {"w": 0.0}), np.zeros((1, 0)))[0, 0])
        == str(evaluate(p, [0.0])[0])
        == "-0.0"
    )


def test_specialize_ignores_whatever_metadata_holds() -> None:
    p = Policy(
        "p",
        [Input("w"), Input("x")],
        [Output("y")],
        [ConstantLeaf([1.0])],
        metadata={"specialized": "by hand"},
    )
    assert dict(specialize(p, {"w": 0.5}).metadata["specialized"]) == {"w": 0.5}


def test_specialize_rejects_bad_values() -> None:
    p = Policy(
        "p", [Input("x", low=0.0, high=1.0), Input("z")], [Output("y")], [ConstantLeaf([0.0])]
    )
    with pytest.raises(IRError, match="outside its declared domain"):
        specialize(p, {"x": 2.0})
    with pytest.raises(IRError, match="finite"):
        specialize(p, {"z": float("nan")})
    with pytest.raises(IRError, match="unknown input"):
        specialize(p, {"q": 0.0})


def _with(row: np.ndarray, i: int, v: float) -> np.ndarray:
    out = row.copy()
    out[i] = v
    return out


def _identical_subtrees(policy: Policy) -> bool:
    keys: dict[int, str] = {}
    for i in range(len(policy.nodes) - 1, -1, -1):
        node = policy.nodes[i]
        if isinstance(node, Split):
            if keys[node.true] == keys[node.false]:
                return True
            keys[i] = (
                f"({node.feature}{node.op}{node.threshold!r}?{keys[node.true]}:{keys[node.false]})"
            )
        else:
            keys[i] = dumps(policy.replace(nodes=[node])).split('"nodes"')[1]
    return False


@settings(max_examples=150, deadline=None)
@given(policies(max_depth=4), st.integers(0, 2**32 - 1))
def test_simplify_is_exact_and_leaves_no_identical_siblings(policy: Policy, seed: int) -> None:
    simple = simplify(policy)
    X = probes(policy, seed)
    X = np.concatenate([X, np.full((1, X.shape[1]), np.nan)])
    _same(policy, simple, X)  # on every input, not only the domain
    assert not _identical_subtrees(simple)
    assert simplify(simple) == simple
    assert len(simple.nodes) <= len(policy.nodes)


def test_simplify_collapses_chains_and_keeps_signed_zeros_apart() -> None:
    a, b = ConstantLeaf([1.0]), ConstantLeaf([1.0])
    p = Policy(
        "p",
        [Input("x")],
        [Output("y")],
        [Split(0, "<=", 0.0, 1, 4), Split(0, "<", 1.0, 2, 3), a, b, ConstantLeaf([1.0])],
    )
    assert simplify(p).nodes == (ConstantLeaf([1.0]),)
    q = Policy(
        "q",
        [Input("x")],
        [Output("y")],
        [Split(0, "<=", 0.0, 1, 2), ConstantLeaf([0.0]), ConstantLeaf([-0.0])],
    )
    assert len(simplify(q).nodes) == 3


def test_round_trip_after_operations() -> None:
    p = Policy(
        "p",
        [Input("x", low=-1.0, high=1.0), Input("z")],
        [Output("y")],
        [
            Split(0, "<=", 0.0, 1, 2),
            LinearLeaf([LinearOutput(0.5, [Term(1, 2.0)])]),
            ConstantLeaf([1.0]),
        ],
    )
    for q in (prune(p), specialize(p, {"z": 0.5}), simplify(p)):
        assert loads(dumps(q)) == q


def test_stats_counts_a_complete_icct_like_tree() -> None:
    """Chapter 7.7.1: a crisp tree with N_l leaves of e-term controllers over d_a outputs
    has 2(N_l - 1) split parameters plus (2e + 1)·d_a per leaf."""
    n_leaves, e, d_a, n_in = 8, 2, 2, 6
    nodes: list[object] = []
    for i in range(n_leaves - 1):
        nodes.append(Split(i % n_in, "<=", 0.1 * i, 2 * i + 1, 2 * i + 2))
    for k in range(n_leaves):
        nodes.append(
            LinearLeaf(
                [
                    LinearOutput(0.0, [Term(k % n_in, 1.0), Term((k + 1) % n_in, 2.0)])
                    for _ in range(d_a)
                ]
            )
        )
    p = Policy(
        "icct", [Input(f"x{i}") for i in range(n_in)], [Output(f"y{j}") for j in range(d_a)], nodes
    )
    s = stats(p)
    assert (s.depth, s.leaves, s.splits, s.linear_leaves) == (3, 8, 7, 8)
    assert s.active_parameters == 2 * (n_leaves - 1) + (2 * e + 1) * d_a * n_leaves
    assert s.features_used == tuple(f"x{i}" for i in range(n_in))


def test_stats_of_a_mixed_unbalanced_tree() -> None:
    """Counted by hand: the false branch is the deep one, leaves of two kinds."""
    p = Policy(
        "m",
        [Input("a"), Input("b"), Input("c")],
        [Output("y"), Output("z")],
        [
            Split(0, "<=", 0.0, 1, 2),
            ConstantLeaf([1.0, 2.0]),
            Split(1, "<", 1.0, 3, 4),
            LinearLeaf([LinearOutput(0.0, [Term(2, 1.0)]), LinearOutput(1.0)]),
            Split(0, "<=", 2.0, 5, 6),
            ConstantLeaf([0.0, 0.0]),
            ConstantLeaf([3.0, 4.0]),
        ],
    )
    s = stats(p)
    assert (s.depth, s.nodes, s.leaves, s.splits) == (3, 7, 4, 3)
    assert (s.constant_leaves, s.linear_leaves, s.categorical_leaves) == (3, 1, 0)
    assert s.features_used == ("a", "b", "c")  # c is read only by a linear term
    assert s.active_parameters == 3 * 2 + 3 * 2 + (1 + 2) + 1
    d = Policy(
        "d",
        [Input("a")],
        [],
        [Split(0, "<=", 0.0, 1, 2), CategoricalLeaf([1.0, 0.0]), CategoricalLeaf([0.5, 0.5])],
        actions=["l", "r"],
    )
    assert stats(d).active_parameters == 2 + 2 + 2 and stats(d).categorical_leaves == 2


def test_simplify_merges_equivalent_spellings() -> None:
    t = 0.5
    below = math.nextafter(t, -math.inf)
    leaf = ConstantLeaf([1.0])

    def two(a: Split, b: Split) -> Policy:
        return Policy(
            "p",
            [Input("x"), Input("w")],
            [Output("y")],
            [Split(1, "<=", 0.0, 1, 4), a, leaf, ConstantLeaf([2.0]), b, leaf, ConstantLeaf([2.0])],
        )

    same_zero = two(Split(0, "<=", -0.0, 2, 3), Split(0, "<=", 0.0, 5, 6))
    assert len(simplify(same_zero).nodes) == 3
    same_cut = two(Split(0, "<", t, 2, 3), Split(0, "<=", below, 5, 6))
    assert len(simplify(same_cut).nodes) == 3
    different = two(Split(0, "<", t, 2, 3), Split(0, "<=", t, 5, 6))
    assert len(simplify(different).nodes) == 7
    as_constant = Policy(
        "p",
        [Input("x")],
        [Output("y")],
        [Split(0, "<=", 0.0, 1, 2), ConstantLeaf([1.5]), LinearLeaf([LinearOutput(1.5)])],
    )
    assert simplify(as_constant).nodes == (ConstantLeaf([1.5]),)


def test_chained_specialize_keeps_every_fixed_value() -> None:
    p = Policy("p", [Input("a"), Input("b"), Input("c")], [Output("y")], [ConstantLeaf([0.0])])
    twice = specialize(specialize(p, {"a": 1.0}), {"b": 2.0})
    assert dict(twice.metadata["specialized"]) == {"a": 1.0, "b": 2.0}
    assert twice.input_names == ("c",)


@pytest.mark.parametrize(
    "bad",
    [
        lambda: Split(0, "<=", math.nan, 1, 2),
        lambda: Split(0, "<=", math.inf, 1, 2),
    ],
)
def test_policies_built_in_python_are_validated_too(bad) -> None:
    with pytest.raises(IRError, match=r"\$\.nodes\[0\]\.split\.threshold"):
        Policy("p", [Input("x")], [Output("y")], [bad(), ConstantLeaf([0.0]), ConstantLeaf([1.0])])
    with pytest.raises(IRError, match=r"\$\.nodes\[0\]\.leaf\.outputs\[0\]\.bias"):
        Policy("p", [Input("x")], [Output("y")], [LinearLeaf([LinearOutput(math.inf)])])
    with pytest.raises(IRError, match=r"\$\.nodes\[0\]\.leaf\.values\[0\]"):
        Policy("p", [Input("x")], [Output("y")], [ConstantLeaf([math.nan])])
    with pytest.raises(IRError, match=r"\$\.metadata\.a\[1\]"):
        Policy(
            "p", [Input("x")], [Output("y")], [ConstantLeaf([0.0])], metadata={"a": [1.0, math.nan]}
        )
    with pytest.raises(IRError, match="plain JSON"):
        Policy("p", [Input("x")], [Output("y")], [ConstantLeaf([0.0])], metadata={"a": object()})
