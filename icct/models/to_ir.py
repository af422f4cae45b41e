"""Exact export of ICCT/IDCT modules to the tree IR, and the way back.

Node i goes left iff ``alpha_i * (w_ik * x_k - c_i) >= 0`` with ``k = argmax_j |w_ij|``,
i.e. iff ``x_k >= c_i / w_ik`` when ``alpha_i * w_ik > 0`` (exported as ``x_k < t``: true
goes right) and iff ``x_k <= c_i / w_ik`` when ``alpha_i * w_ik < 0`` (``x_k <= t``: true
goes left), so an input exactly at the float64 threshold goes where the model sends it.
A node with ``alpha_i * w_ik == 0`` decides the same for every input and is exported as a
split every finite input passes. A soft model is exported as its post-hoc crisp tree.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from ..ir import (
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
)
from ..ir.model import Leaf, Node, Op, thaw
from .tree import ICCT, IDCT, check_leaves

BIG = sys.float_info.max


def _array(t: torch.Tensor) -> np.ndarray:
    return t.detach().cpu().double().numpy()


def crisp_split(i: int, weight: np.ndarray, comparator: float, alpha: float) -> Split:
    """Heap node ``i`` of a crisp tree that goes left iff α·(w_k·x_k − c) >= 0 for the
    feature k of largest |w|, as an IR split: threshold c/w_k, and the operator and sides
    chosen so a tie goes left, as the model sends it (shared by ICCT/IDCT and PNT)."""
    k = int(np.argmax(np.abs(weight)))
    w = float(weight[k])
    left, right = 2 * i + 1, 2 * i + 2
    if alpha == 0 or w == 0:
        go_left = alpha == 0 or -alpha * comparator >= 0
        return Split(k, "<=", BIG, left if go_left else right, right if go_left else left)
    threshold = comparator / w
    op: Op
    if (alpha > 0) == (w > 0):  # left iff x >= t
        op, true, false = "<", right, left
    else:  # left iff x <= t
        op, true, false = "<=", left, right
    if math.isinf(threshold):  # the same answer for every finite input
        op, threshold = ("<=", BIG) if threshold > 0 else ("<", -BIG)
    return Split(k, op, threshold, true, false)


def _splits(model: ICCT | IDCT) -> list[Split]:
    weight, comp, alpha = (_array(p) for p in (model.node_weight, model.comparator, model.alpha))
    return [
        crisp_split(i, weight[i], float(comp[i]), float(alpha[i])) for i in range(model.n_nodes)
    ]


def _icct_leaves(model: ICCT) -> list[Leaf]:
    if model.leaf_kind == "static":
        return [ConstantLeaf(tuple(row)) for row in _array(model.leaf_value).tolist()]
    weight, bias = _array(model.leaf_weight), _array(model.leaf_bias)
    if model.leaf_kind == "complete":
        return [
            LinearLeaf(
                tuple(
                    LinearOutput(
                        float(bias[li, o]),
                        tuple(Term(j, float(c)) for j, c in enumerate(weight[li, o])),
                    )
                    for o in range(model.n_outputs)
                )
            )
            for li in range(model.leaves)
        ]
    with torch.no_grad():
        picked = model.selection()[1].cpu().numpy()
    leaves: list[Leaf] = []
    for li in range(model.leaves):
        outs = []
        for o in range(model.n_outputs):
            features = [int(j) for j in picked[li, o]]
            summed = 0.0
            for j in features:
                summed += float(bias[li, o, j])
            outs.append(
                LinearOutput(summed, tuple(Term(j, float(weight[li, o, j])) for j in features))
            )
        leaves.append(LinearLeaf(tuple(outs)))
    return leaves


def _idct_leaves(model: IDCT) -> list[Leaf]:
    logits = _array(model.leaf_logits)
    shifted = np.exp(logits - logits.max(axis=1, keepdims=True))
    return [CategoricalLeaf(tuple(row)) for row in (shifted / shifted.sum(axis=1, keepdims=True))]


def to_policy(
    model: ICCT | IDCT,
    *,
    template: Policy | None = None,
    name: str = "icct",
    inputs: Sequence[Input] | None = None,
    outputs: Sequence[Output] | None = None,
    actions: Sequence[str] | None = None,
    transform: Transform | None = None,
    metadata: Mapping[str, Any] | None = None,
) -> Policy:
    """The IR policy the (crisp, or post-hoc crispified) model computes.

    Names, domains and metadata come from ``template`` (a policy of the same shape) or from
    ``inputs``/``outputs``/``actions`` (generic ``x0..``, ``y0..``, ``a0..`` otherwise);
    ``transform``, when given, is the deployed transform of every output.
    """
    if template is not None:
        name, inputs, metadata = template.name, template.inputs, thaw(template.metadata)
        outputs, actions = template.outputs, template.actions
    discrete = isinstance(model, IDCT)
    inputs = list(inputs) if inputs is not None else [Input(f"x{i}") for i in range(model.n_inputs)]
    if isinstance(model, IDCT):
        actions = (
            list(actions) if actions is not None else [f"a{i}" for i in range(model.n_actions)]
        )
        outputs = []
    else:
        outputs = (
            list(outputs)
            if outputs is not None
            else [Output(f"y{j}") for j in range(model.n_outputs)]
        )
        if transform is not None:
            outputs = [Output(o.name, o.unit, transform, o.description) for o in outputs]
        actions = None
    if len(inputs) != model.n_inputs:
        raise IRError(f"the model has {model.n_inputs} inputs, {len(inputs)} names given")
    want = model.n_actions if discrete else model.n_outputs
    given = len(outputs) if actions is None else len(actions)
    if given != want:
        raise IRError(
            f"the model has {want} {'actions' if discrete else 'outputs'}, {given} names given"
        )
    leaves = _idct_leaves(model) if isinstance(model, IDCT) else _icct_leaves(model)
    nodes: list[Node] = [*_splits(model), *leaves]
    meta = {"source": "icct", "variant": model.variant, "leaves": model.leaves}
    if model.mode == "soft":
        meta["crispified"] = "post-hoc (prior work, chapter 7.2.1)"
    if metadata is not None:
        meta = {**meta, **metadata}
    return Policy(
        name,
        tuple(inputs),
        tuple(outputs),
        tuple(nodes),
        tuple(actions) if actions is not None else None,
        metadata=meta,
    )


def _heap_order(policy: Policy) -> tuple[list[int | None], list[int]]:
    """Node ids of the splits and of the leaves in ICCT heap order (left = the child the
    model sends ``x_k <= t`` / ``x_k >= t`` to). A leaf above the deepest level is repeated
    below a stand-in split (None) with itself on both sides, so the module is complete
    and computes the same function."""
    level: list[int] = [0]
    splits: list[int | None] = []
    while any(isinstance(policy.nodes[i], Split) for i in level):
        nxt: list[int] = []
        for i in level:
            s = policy.nodes[i]
            if isinstance(s, Split):
                splits.append(i)
                nxt.extend((s.true, s.false) if s.op == "<=" else (s.false, s.true))
            else:
                splits.append(None)
                nxt.extend((i, i))
        level = nxt
    return splits, level


def from_policy(policy: Policy, *, dtype: torch.dtype = torch.float64) -> ICCT | IDCT:
    """An ICCT (continuous) or IDCT (discrete) module computing ``policy``'s leaf values
    (before the output transform), for fine-tuning an edited tree.

    A tree that is not complete (pruned or edited) is completed: a shallow leaf is
    repeated below stand-in splits on ``x0 <= 0`` whose two sides are the same leaf, so the
    function is unchanged (``icct.ir.simplify`` folds the copies back after re-export).
    Linear leaves with fewer terms than the most have are padded with zero coefficients;
    an all-terms-in-order tree loads as complete leaves. In float64 the module re-exports
    to the same policy for complete trees this module exported.
    """
    splits, leaf_ids = _heap_order(policy)
    n = len(policy.inputs)
    leaves = [policy.nodes[i] for i in leaf_ids]
    check_leaves(len(leaves))
    if policy.is_discrete:
        model: ICCT | IDCT = IDCT(n, len(policy.actions or ()), len(leaves), dtype=dtype)
    else:
        model = ICCT(n, len(policy.outputs), len(leaves), _leaf_features(leaves, n), dtype=dtype)
    with torch.no_grad():
        weight = torch.zeros_like(model.node_weight)
        for pos, i in enumerate(splits):
            if i is None:  # stand-in: both sides hold the same leaf
                weight[pos, 0] = -1.0
                model.comparator[pos] = 0.0
                continue
            s = policy.nodes[i]
            assert isinstance(s, Split)
            sign = -1.0 if s.op == "<=" else 1.0  # "<=": left iff -x >= -t
            weight[pos, s.feature] = sign
            model.comparator[pos] = sign * s.threshold
        model.node_weight.copy_(weight)
        model.alpha.fill_(1.0)
        if isinstance(model, IDCT):
            cats = [leaf for leaf in leaves if isinstance(leaf, CategoricalLeaf)]
            assert len(cats) == len(leaves)  # a discrete policy has only categorical leaves
            probs = torch.tensor([leaf.probs for leaf in cats], dtype=dtype)
            model.leaf_logits.copy_(torch.log(probs.clamp_min(1e-300)))
        else:
            _load_leaves(model, leaves)
    return model


def _leaf_features(leaves: list[Any], n: int) -> int | None:
    if all(isinstance(leaf, ConstantLeaf) for leaf in leaves):
        return 0
    if not all(isinstance(leaf, ConstantLeaf | LinearLeaf) for leaf in leaves):
        raise IRError("a continuous ICCT needs constant or linear leaves")
    if all(
        isinstance(leaf, LinearLeaf)
        and all([t.feature for t in out.terms] == list(range(n)) for out in leaf.outputs)
        for leaf in leaves
    ):
        return None
    return max(
        len(out.terms) for leaf in leaves if isinstance(leaf, LinearLeaf) for out in leaf.outputs
    )  # 0 (static) when no leaf has a term


def _load_leaves(model: ICCT, leaves: list[Any]) -> None:
    kind = model.leaf_kind
    if kind == "static":
        values = [
            leaf.values if isinstance(leaf, ConstantLeaf) else [out.bias for out in leaf.outputs]
            for leaf in leaves
        ]
        model.leaf_value.copy_(torch.tensor(values, dtype=model.leaf_value.dtype))
        return
    for p in (model.leaf_weight, model.leaf_bias):
        p.zero_()
    if kind == "sparse":
        model.leaf_selector.zero_()
    e = model.features or 0
    terms: tuple[Term, ...]
    for li, leaf in enumerate(leaves):
        for o in range(model.n_outputs):
            if isinstance(leaf, ConstantLeaf):
                bias, terms = leaf.values[o], ()
            else:
                bias, terms = leaf.outputs[o].bias, leaf.outputs[o].terms
            if kind == "complete":
                model.leaf_bias[li, o] = bias
                for t in terms:
                    model.leaf_weight[li, o, t.feature] = t.coef
                continue
            used = [t.feature for t in terms]
            padding = [j for j in range(model.n_inputs) if j not in used][: e - len(used)]
            order = used + padding
            for rank, j in enumerate(order):
                model.leaf_selector[li, o, j] = float(e - rank)  # picked in this order
            for t in terms:
                model.leaf_weight[li, o, t.feature] = t.coef
            model.leaf_bias[li, o, order[0]] = bias
