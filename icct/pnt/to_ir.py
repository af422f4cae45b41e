"""Exact export of a PNT to the tree IR as its discretized decision tree (chapter 6.2.3).

The discretized node i goes left iff ``α·(β_ik·x_k − φ_ik) >= 0`` with ``k = argmax ψ_i``:
the same rule as an IDCT node whose weight row is ``β_ik·e_k``, so the threshold
``φ_ik/β_ik``, the operator and the tie direction come from ``icct.models.to_ir`` (ties
land where the model sends them). Leaves are ``CategoricalLeaf`` one-hots of each leaf's
argmax. Inputs are the state features and then ``omega0..`` with role "embedding" declared
on the embedding range [0, 1]; ``icct.ir.specialize`` with a person's ω gives their tree.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..ir import CategoricalLeaf, Input, Policy, specialize
from ..ir.model import Node
from ..models.to_ir import crisp_split
from .datasets.base import Bounds, Dataset
from .model import PNT
from .samples import classes, feature_bounds, feature_names

EMBEDDING_RANGE = (0.0, 1.0)


def embedding_names(dim: int) -> list[str]:
    return [f"omega{j}" for j in range(dim)]


def _nodes(model: PNT) -> list[Node]:
    beta = model.beta.detach().double().numpy()
    phi = model.phi.detach().double().numpy()
    alpha = float(model.alpha.detach())
    picked = model.selected().numpy()
    nodes: list[Node] = []
    for i, k in enumerate(picked):
        weight = np.zeros(model.n_inputs)
        weight[k] = beta[i, k]
        nodes.append(crisp_split(i, weight, float(phi[i, k]), alpha))
    logits = model.leaf_logits.detach().double().numpy()
    for row in logits:
        probs = np.zeros(model.n_classes)
        probs[int(np.argmax(row))] = 1.0
        nodes.append(CategoricalLeaf(tuple(probs)))
    return nodes


def to_policy(
    model: PNT,
    names: Sequence[str],
    bounds: Sequence[Bounds],
    actions: Sequence[str],
    *,
    name: str = "pnt",
    metadata: Mapping[str, Any] | None = None,
) -> Policy:
    """The discretized ``model`` as a discrete IR policy over ``names`` (state features, with
    declared ``bounds``) followed by the embedding inputs."""
    if len(names) != model.n_features or len(bounds) != model.n_features:
        raise ValueError(
            f"the model has {model.n_features} state features, "
            f"{len(names)} names and {len(bounds)} bounds given"
        )
    if len(actions) != model.n_classes:
        raise ValueError(f"the model has {model.n_classes} classes, {len(actions)} given")
    inputs = [Input(n, low=lo, high=hi) for n, (lo, hi) in zip(names, bounds, strict=True)]
    inputs += [
        Input(
            n,
            low=EMBEDDING_RANGE[0],
            high=EMBEDDING_RANGE[1],
            role="embedding",
            description="person embedding",
        )
        for n in embedding_names(model.embedding_dim)
    ]
    meta = {
        "source": "pnt",
        "depth": model.depth,
        "embedding_dim": model.embedding_dim,
        "discretized": "argmax psi per node, alpha -> inf, argmax leaf PMF (chapter 6.2.3)",
    }
    return Policy(
        name,
        tuple(inputs),
        (),
        tuple(_nodes(model)),
        tuple(actions),
        metadata={**meta, **(metadata or {})},
    )


def dataset_policy(model: PNT, dataset: Dataset) -> Policy:
    """``to_policy`` with the dataset's feature names, domains and classes; a pairwise
    dataset's tree compares two actions (classes ``prefer_other``/``prefer_this``)."""
    meta: dict[str, Any] = {
        "dataset": dataset.name,
        "head": "pairwise" if dataset.pairwise else "pointwise",
    }
    if dataset.pairwise:
        meta["decision_rule"] = (
            "inputs are [context, x_a - x_b, omega]; prefer_this means "
            "a over b; the chosen action maximizes the number of b it "
            "is preferred over (eq. 6.6), lowest index on ties"
        )
        meta["actions"] = list(dataset.action_names)
    return to_policy(
        model,
        feature_names(dataset),
        feature_bounds(dataset),
        classes(dataset),
        name=f"pnt_{dataset.name}",
        metadata=meta,
    )


def person_policy(policy: Policy, embedding: Sequence[float]) -> Policy:
    """A person's own tree: the embedding inputs fixed to ``embedding`` and folded away
    (``icct.ir.specialize``); splits on ω vanish, the rest routes identically."""
    names = [i.name for i in policy.inputs if i.role == "embedding"]
    if len(names) != len(embedding):
        raise ValueError(
            f"the policy has {len(names)} embedding inputs, {len(embedding)} values given"
        )
    return specialize(policy, dict(zip(names, (float(v) for v in embedding), strict=True)))
