"""Leaf boxes: exact sets of domain inputs per leaf, checked against the evaluator."""

from __future__ import annotations

import math
from fractions import Fraction
from itertools import product

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from icct.ir import (
    Box,
    ConstantLeaf,
    Input,
    Interval,
    IRError,
    Output,
    Policy,
    Split,
    in_domain,
    leaf_boxes,
    leaf_index,
)
from tests.support.strategies import policies, probes


@settings(max_examples=150, deadline=None)
@given(policies(), st.integers(0, 2**32 - 1))
def test_every_domain_input_lies_in_exactly_the_box_of_its_leaf(policy: Policy, seed: int) -> None:
    boxes = leaf_boxes(policy)
    X = probes(policy, seed, count=100)
    X = X[in_domain(policy, X)]
    reached = leaf_index(policy, X)
    for leaf, box in boxes.items():
        np.testing.assert_array_equal(box.contains(X), reached == leaf)
    assert set(np.unique(reached)) <= set(boxes)


@settings(max_examples=150, deadline=None)
@given(policies(), st.integers(0, 2**32 - 1))
def test_box_corners_reach_their_leaf(policy: Policy, seed: int) -> None:
    """The extreme float64 inputs of each box (its float corners) really reach the leaf,
    so no box is larger than its leaf's region; unreached leaves have no box."""
    rng = np.random.default_rng(seed)
    boxes = leaf_boxes(policy)
    for leaf, box in boxes.items():
        ends = []
        for iv in box:
            lo, hi = iv.float_bounds()
            assert lo <= hi
            lo = max(lo, -1e6) if math.isinf(iv.low) else lo
            hi = min(hi, 1e6) if math.isinf(iv.high) else hi
            ends.append((lo, hi))
        corners = np.array(list(product(*ends)))
        if len(corners) > 64:
            corners = corners[rng.choice(len(corners), 64, replace=False)]
        assert (leaf_index(policy, corners) == leaf).all()
        assert box.contains(corners).all()


def test_open_and_closed_ends_follow_the_operator() -> None:
    p = Policy(
        "p",
        [Input("x", low=-1.0, high=1.0)],
        [Output("y")],
        [
            Split(0, "<=", 0.5, 1, 2),
            Split(0, "<", 0.0, 3, 4),
            ConstantLeaf([3.0]),
            ConstantLeaf([1.0]),
            ConstantLeaf([2.0]),
        ],
    )
    boxes = leaf_boxes(p)
    assert boxes[3][0] == Interval(-1.0, 0.0, True, False)
    assert boxes[4][0] == Interval(0.0, 0.5, True, True)
    assert boxes[2][0] == Interval(0.5, 1.0, False, True)


def test_unreachable_leaves_have_no_box() -> None:
    p = Policy(
        "p",
        [Input("x", low=0.0, high=1.0)],
        [Output("y")],
        [Split(0, "<", 0.0, 1, 2), ConstantLeaf([1.0]), ConstantLeaf([2.0])],
    )
    assert set(leaf_boxes(p)) == {2}
    # x <= 0 keeps x == 0 reachable.
    q = Policy(
        "p",
        [Input("x", low=0.0, high=1.0)],
        [Output("y")],
        [Split(0, "<=", 0.0, 1, 2), ConstantLeaf([1.0]), ConstantLeaf([2.0])],
    )
    assert set(leaf_boxes(q)) == {1, 2}


def test_an_interval_with_no_double_inside_is_empty() -> None:
    t = 1.0
    nxt = math.nextafter(t, 2.0)
    assert Interval(t, nxt, False, False).is_empty()
    assert not Interval(t, nxt, False, True).is_empty()
    p = Policy(
        "p",
        [Input("x")],
        [Output("y")],
        [
            Split(0, "<=", t, 1, 2),
            ConstantLeaf([1.0]),
            Split(0, "<", nxt, 3, 4),
            ConstantLeaf([2.0]),
            ConstantLeaf([3.0]),
        ],
    )
    assert set(leaf_boxes(p)) == {1, 4}


def test_given_domain_is_intersected_with_the_declared_one() -> None:
    p = Policy(
        "p",
        [Input("x", low=0.0, high=1.0), Input("u")],
        [Output("y")],
        [Split(0, "<=", 0.5, 1, 2), ConstantLeaf([1.0]), ConstantLeaf([2.0])],
    )
    assert set(leaf_boxes(p, {"x": (0.7, 3.0)})) == {2}
    assert leaf_boxes(p, {"x": (0.7, 3.0)})[2][0] == Interval(0.7, 1.0, True, True)
    assert set(leaf_boxes(p, Box([Interval(-1.0, 0.5, True, False), Interval()]))) == {1}
    with pytest.raises(IRError, match="does not meet"):
        leaf_boxes(p, {"x": (2.0, 3.0)})
    with pytest.raises(IRError, match="unknown input"):
        leaf_boxes(p, {"nope": (0.0, 1.0)})
    with pytest.raises(IRError, match="low"):
        leaf_boxes(p, {"x": (0.9, 0.1)})


@pytest.mark.parametrize(
    ("end", "message"),
    [
        ("0.5", "must be real numbers .* got str '0.5'"),
        (True, "must be real numbers .* got bool True"),
        (np.bool_(True), "must be real numbers .* got bool"),
        (2**53 + 1, "end 9007199254740993 is not a float64 number"),
        (np.int64(2**53 + 1), r"end np.int64\(9007199254740993\) is not a float64 number"),
        (np.uint64(2**64 - 1), r"np.uint64\(18446744073709551615\) is not a float64 number"),
        (Fraction(1, 3), r"end Fraction\(1, 3\) is not a float64 number"),
        (np.longdouble(1) / 3, "is not a float64 number"),
        (10**400, "an end beyond the float64 range"),
    ],
)
def test_box_ends_are_doubles_as_given_or_an_error_naming_them(end: object, message: str) -> None:
    """A box end is a real number float64 holds exactly (not a string or bool, not an
    integer or rational it would round, whatever its type), by every path that reads
    boxes: a mapping through the leaf boxes and through the bounds' fast reading, and an
    Interval."""
    from verify import output_range

    p = Policy("p", [Input("x", low=0.0, high=1.0)], [Output("y")], [ConstantLeaf([1.0])])
    for analysis in (leaf_boxes, output_range):
        with pytest.raises(IRError, match=message):
            analysis(p, {"x": (end, None)})
    with pytest.raises(IRError, match=message):
        Interval(end, math.inf)  # type: ignore[arg-type]
    with pytest.raises(IRError, match=message):
        Interval.closed(None, end)  # type: ignore[arg-type]


def test_exact_box_ends_of_any_real_type_are_read_as_their_doubles() -> None:
    p = Policy("p", [Input("x", low=0.0, high=1.0)], [Output("y")], [ConstantLeaf([1.0])])
    exact = leaf_boxes(p, {"x": (np.float64(0.25), np.int64(1))})[0][0]
    assert exact == Interval(0.25, 1.0, True, True)
    assert leaf_boxes(p, {"x": (Fraction(1, 4), 2**0)})[0][0] == exact
    assert leaf_boxes(p, Box((Interval(Fraction(1, 4), np.int64(1), True, True),)))[0][0] == exact
    assert type(Interval(np.int64(2**53), 2**60).low) is float
    for end in (math.nan, math.inf):
        with pytest.raises(IRError, match="ends must be finite"):
            leaf_boxes(p, {"x": (end, None)})


def test_infinite_ends_are_open() -> None:
    iv = Interval.closed(None, 2.0)
    assert iv == Interval(-math.inf, 2.0, False, True)
    assert not iv.contains(-math.inf) and iv.contains(-1e308) and not iv.contains(math.nan)


def test_leaf_boxes_are_in_node_order_and_a_disjoint_box_is_an_error() -> None:
    p = Policy(
        "p",
        [Input("x", low=0.0, high=1.0)],
        [Output("y")],
        [
            Split(0, "<=", 0.5, 1, 4),
            Split(0, "<=", 0.25, 2, 3),
            ConstantLeaf([1.0]),
            ConstantLeaf([2.0]),
            ConstantLeaf([3.0]),
        ],
    )
    assert list(leaf_boxes(p)) == [2, 3, 4]
    with pytest.raises(IRError, match="does not meet"):
        leaf_boxes(p, Box([Interval(2.0, 3.0, True, True)]))
