"""Inputs with names are taken by name: a DataFrame, a structured array or a dict with the
columns in another order computes what the positional array computes; missing or extra
names are refused."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from icct.ir import IRError, Policy, evaluate, in_domain, leaf_index, path
from tests.support.strategies import domain_samples, policies


def _named_forms(policy: Policy, X: np.ndarray, order: list[int]) -> list[object]:
    names = [policy.input_names[i] for i in order]
    frame = pd.DataFrame({n: X[:, i] for n, i in zip(names, order, strict=True)})
    record = np.zeros(len(X), dtype=[(n, np.float64) for n in names])
    for n, i in zip(names, order, strict=True):
        record[n] = X[:, i]
    mapping = {n: X[:, i] for n, i in zip(names, order, strict=True)}
    return [frame, record, mapping]


@settings(max_examples=40, deadline=None)
@given(policies(), st.integers(0, 2**32 - 1), st.randoms(use_true_random=False))
def test_named_batches_in_any_order_equal_the_positional_array(
    policy: Policy, seed: int, rnd
) -> None:
    X = domain_samples(policy, np.random.default_rng(seed), 20)
    order = list(range(len(policy.inputs)))
    rnd.shuffle(order)
    want = (evaluate(policy, X), leaf_index(policy, X), in_domain(policy, X))
    for named in _named_forms(policy, X, order):
        got = (evaluate(policy, named), leaf_index(policy, named), in_domain(policy, named))
        for a, b in zip(got, want, strict=True):
            assert np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True), type(named)


@settings(max_examples=25, deadline=None)
@given(policies(), st.integers(0, 2**32 - 1))
def test_one_named_input_is_one_input(policy: Policy, seed: int) -> None:
    x = domain_samples(policy, np.random.default_rng(seed), 1)[0]
    names = list(reversed(policy.input_names))
    want = evaluate(policy, x)
    values = {n: x[policy.input_names.index(n)] for n in names}
    record = np.zeros(1, dtype=[(n, np.float64) for n in names])
    for n in names:
        record[n] = values[n]
    forms = [values, record[0]]
    if names:
        forms.append(pd.Series(values))
    for one in forms:
        assert np.array_equal(np.asarray(evaluate(policy, one)), np.asarray(want), equal_nan=True)
        assert path(policy, one) == path(policy, x)


def _policy() -> Policy:
    from icct.ir import ConstantLeaf, Input, Output, Split

    return Policy(
        "p",
        [Input("a"), Input("b")],
        [Output("y")],
        [Split(0, "<=", 0.0, 1, 2), ConstantLeaf([1.0]), ConstantLeaf([2.0])],
    )


def test_the_issue_case_columns_swapped() -> None:
    p = _policy()
    frame = pd.DataFrame({"b": [5.0, 5.0], "a": [-1.0, 1.0]})
    assert evaluate(p, frame).tolist() == [[1.0], [2.0]]
    assert evaluate(p, frame.to_numpy()).tolist() == [[2.0], [2.0]]  # by position: b first


@pytest.mark.parametrize(
    ("given_", "says"),
    [
        (pd.DataFrame({"a": [1.0]}), "missing inputs: 'b'"),
        (pd.DataFrame({"a": [1.0], "b": [1.0], "c": [1.0]}), "unknown names: 'c'"),
        ({"a": 1.0, "B": 2.0}, "missing inputs: 'b'; unknown names: 'B'"),
        (np.zeros(2, dtype=[("a", float), ("c", float)]), "unknown names: 'c'"),
        ({"a": [1.0, 2.0], "b": [1.0]}, "different shapes"),
        ({"a": "x", "b": 1.0}, "input 'a' must be real numbers"),
        (pd.DataFrame([[1.0, 2.0]], columns=["a", "a"]), "more than once"),
        (pd.DataFrame([[1.0, 2.0]], columns=["a", 0]), "mix names and positions"),
        ({"a": [[1.0]], "b": [[1.0]]}, "1-D column"),
    ],
)
def test_missing_extra_and_bad_names_are_refused(given_: object, says: str) -> None:
    with pytest.raises(IRError, match=says.replace("(", r"\(").replace(")", r"\)")):
        evaluate(_policy(), given_)


def test_a_frame_without_names_is_positional() -> None:
    p = _policy()
    X = np.array([[-1.0, 5.0], [1.0, 5.0]])
    assert np.array_equal(evaluate(p, pd.DataFrame(X)), evaluate(p, X))


def test_icct_ir_does_not_import_pandas() -> None:
    code = (
        "import sys, icct.ir as ir\n"
        "p = ir.load('examples/lane_change.json')\n"
        "ir.evaluate(p, {n: [0.0, 1.0] for n in p.input_names})\n"
        "assert 'pandas' not in sys.modules\n"
    )
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    subprocess.run([sys.executable, "-c", code], check=True, cwd=root)
