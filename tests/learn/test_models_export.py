"""The exported IR is the model: crisp torch forward vs the reference evaluator, round trips."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings

from icct.ir import (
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
    dumps,
    evaluate,
    leaf_index,
    loads,
    simplify,
    stats,
)
from icct.models import ICCT, IDCT, from_policy, to_policy
from tests.support.models_helpers import near_threshold, probe_inputs, randomize_signs
from tests.support.strategies import policies

ROWS = 10_000

VARIANTS = {
    "icct-static": lambda: ICCT(5, 2, 8, 0),
    "icct-2-feature": lambda: ICCT(5, 2, 8, 2),
    "icct-1-feature-16": lambda: ICCT(5, 1, 16, 1),
    "icct-complete": lambda: ICCT(5, 2, 8, None),
    "icct-l1": lambda: ICCT(5, 2, 8, None, l1=1e-3),
    "icct-gumbel": lambda: ICCT(5, 2, 8, 2, gumbel=True),
    "icct-float64": lambda: ICCT(5, 2, 8, 2, dtype=torch.float64),
    "cddt": lambda: ICCT(5, 2, 8, 0, mode="soft"),
    "cddt-controllers": lambda: ICCT(5, 2, 8, None, mode="soft"),
    "idct": lambda: IDCT(5, 3, 8),
    "cddt-discrete": lambda: IDCT(5, 3, 8, mode="soft"),
}


def _crisp_outputs(model: ICCT | IDCT, x: np.ndarray) -> np.ndarray:
    crisp = model.crispified().eval()
    with torch.no_grad():
        xt = torch.as_tensor(x, dtype=crisp.node_weight.dtype)
        return (crisp(xt).argmax(dim=1) if isinstance(crisp, IDCT) else crisp(xt)).numpy()


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_crisp_forward_equals_exported_ir(variant: str) -> None:
    torch.manual_seed(1)
    model = VARIANTS[variant]()
    randomize_signs(model, seed=2)
    model.eval()
    policy = to_policy(model)
    x = probe_inputs(policy, ROWS, seed=3)
    with torch.no_grad():
        model_leaf = model.leaf_index(torch.as_tensor(x, dtype=model.node_weight.dtype)).numpy()
    ir_leaf = leaf_index(policy, x)
    disagree = model_leaf != ir_leaf
    # Disagreements exist only where float arithmetic rounds an input onto the other side.
    assert not (disagree & ~near_threshold(policy, x)).any()
    assert disagree.sum() <= (ROWS // 2)
    assert (~disagree[ROWS // 2 :]).all(), "a Gaussian input was routed differently"
    agree = ~disagree
    got = _crisp_outputs(model, x)
    if isinstance(model, IDCT):
        assert np.array_equal(got[agree], evaluate(policy, x)[agree])
    else:
        np.testing.assert_allclose(
            got[agree], evaluate(policy, x, raw=True)[agree], rtol=1e-5, atol=1e-5
        )


def test_ties_go_where_the_model_sends_them_in_float64() -> None:
    torch.manual_seed(4)
    model = ICCT(3, 1, 4, 1, dtype=torch.float64)
    randomize_signs(model, seed=5)
    policy = to_policy(model)
    x = probe_inputs(policy, 2000, seed=6)[:1000]  # all at or beside a threshold
    with torch.no_grad():
        got = model.leaf_index(torch.as_tensor(x)).numpy()
    # In float64 only the product/quotient rounding of w*x vs c can differ.
    disagree = got != leaf_index(policy, x)
    assert disagree.mean() < 0.2
    assert not (disagree & ~near_threshold(policy, x)).any()


def test_soft_tree_differs_from_its_post_hoc_crisp_tree() -> None:
    """The inconsistency of prior-work crispification (chapter 7.2.1) is reproducible."""
    torch.manual_seed(7)
    soft = ICCT(5, 1, 8, None, mode="soft").eval()
    x = torch.randn(2000, 5)
    with torch.no_grad():
        gap = (soft(x) - soft.crispified()(x)).abs().mean().item()
    assert gap > 0.01
    assert to_policy(soft).metadata["crispified"].startswith("post-hoc")


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_round_trip_ir_module_ir_is_identical(variant: str) -> None:
    torch.manual_seed(8)
    model = VARIANTS[variant]()
    randomize_signs(model, seed=9)
    first = to_policy(model, name="rt", metadata={"note": "x"})
    again = to_policy(from_policy(loads(dumps(first))), template=first)
    if isinstance(model, IDCT):  # probabilities go through log and softmax again
        assert again.replace(nodes=first.nodes) == first
        for a, b in zip(first.nodes, again.nodes, strict=True):
            if isinstance(a, Split):
                assert a == b
            else:
                np.testing.assert_allclose(a.probs, b.probs, rtol=1e-12)
    else:
        assert dumps(again) == dumps(first)


def _hand_tree() -> Policy:
    """A complete tree written by hand, node ids not in heap order, both operators."""
    lin = LinearLeaf((LinearOutput(0.5, (Term(1, 2.0),)),))
    nodes = [
        Split(0, "<", 0.25, 1, 2),
        Split(1, "<=", -1.0, 5, 6),
        Split(1, "<", 2.0, 3, 4),
        ConstantLeaf((1.0,)),
        lin,
        ConstantLeaf((-3.0,)),
        LinearLeaf((LinearOutput(-0.0, (Term(0, 1.0), Term(1, -1.0))),)),
    ]
    return Policy(
        "hand",
        (Input("a", low=-5, high=5), Input("b")),
        (Output("u", transform=Transform("clip", -1, 1)),),
        tuple(nodes),
    )


def test_user_tree_loads_and_computes_the_same() -> None:
    policy = _hand_tree()
    model = from_policy(policy)
    assert isinstance(model, ICCT) and model.features == 2
    x = probe_inputs(policy, 4000, seed=10)
    with torch.no_grad():
        got = model(torch.as_tensor(x)).numpy()
    np.testing.assert_allclose(got, evaluate(policy, x, raw=True), rtol=1e-12, atol=1e-12)
    again = to_policy(model, template=policy)
    assert np.array_equal(evaluate(again, x), evaluate(policy, x))


@settings(max_examples=60, deadline=None)
@given(policy=policies(max_depth=4))
def test_incomplete_tree_is_completed_without_changing_the_function(policy: Policy) -> None:
    model = from_policy(policy)
    x = probe_inputs(policy, 300, seed=11)
    with torch.no_grad():
        got = model(torch.as_tensor(x)).numpy()
    # torch sums a leaf's terms in its own order: equal up to rounding, routing exact
    np.testing.assert_allclose(got, evaluate(policy, x, raw=True), rtol=1e-9, atol=1e-12)
    again = to_policy(model, template=policy)
    folded = simplify(again)
    assert stats(folded).leaves <= stats(policy).leaves
    want = np.asarray(evaluate(policy, x, raw=True))
    for p in (again, folded):
        np.testing.assert_allclose(evaluate(p, x, raw=True), want, rtol=1e-9, atol=1e-12)


def test_names_and_transform_reach_the_ir() -> None:
    model = ICCT(2, 1, 2, 1)
    ins = [Input("angle", "rad", -0.2, 0.2), Input("rate", "rad/s")]
    policy = to_policy(
        model,
        inputs=ins,
        outputs=[Output("force", "N")],
        transform=Transform("tanh_affine", -3.0, 3.0),
    )
    assert policy.input_names == ("angle", "rate")
    assert policy.outputs[0].transform == Transform("tanh_affine", -3.0, 3.0)
    assert to_policy(model).input_names == ("x0", "x1")
    with pytest.raises(IRError, match="2 inputs, 1 names"):
        to_policy(model, inputs=ins[:1])
