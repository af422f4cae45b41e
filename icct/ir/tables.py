"""The leaf table: every leaf's arithmetic as arrays, built once per policy.

One table serves every way of computing a policy's output — the reference evaluator,
the verifier's leaf forms, the SMT and LP encodings, code generation — so they all read
the same numbers in the same order. A linear leaf's value is ``bias + Σ coef·x[feature]``
summed left to right in the stored order of its terms (the order the evaluator, the
generated code and the float bounds assume); ``terms`` keeps that order, the slot arrays
hold it as arrays, and ``coef`` is the same leaf as a dense (L, m, n) matrix. Constant
leaves have a bias and no terms; categorical leaves keep their probabilities as the bias
and ``action`` holds each one's argmax (the first of equal probabilities).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .model import CategoricalLeaf, ConstantLeaf, LinearLeaf, Policy, Split

Terms = tuple[tuple[int, float], ...]  # (feature, coef) in the stored order


@dataclass(frozen=True)
class LeafTable:
    """The leaves of one policy in node order; row ``r`` is leaf ``leaf[r]``."""

    leaf: np.ndarray  # (L,) node ids
    row: dict[int, int]  # node id -> row
    bias: np.ndarray  # (L, m) constant values, linear biases, or probabilities (discrete)
    terms: tuple[tuple[Terms, ...], ...]  # [row][output]
    slot_feature: np.ndarray  # (L, m, S) intp: the s-th term's feature
    slot_coef: np.ndarray  # (L, m, S) float64: the s-th term's coefficient
    slot_used: np.ndarray  # (L, m, S) bool: whether the s-th term exists
    n_inputs: int

    @cached_property
    def coef(self) -> np.ndarray:
        """(L, m, n) float64: each leaf's coefficients as a dense matrix (0 where unused)."""
        dense = np.zeros((*self.bias.shape, self.n_inputs))
        r, j, s = np.nonzero(self.slot_used)
        dense[r, j, self.slot_feature[r, j, s]] = self.slot_coef[r, j, s]
        return dense

    @cached_property
    def action(self) -> np.ndarray:
        """(L,) intp: each categorical leaf's argmax action (discrete policies)."""
        return np.argmax(self.bias, axis=1) if self.bias.shape[1] else np.zeros(0, np.intp)


def leaf_table(policy: Policy) -> LeafTable:
    """The policy's ``LeafTable``, built on first use and kept on the policy."""
    return policy.memo("ir.leaf_table", lambda: _build(policy))


def _build(policy: Policy) -> LeafTable:
    nodes = policy.nodes
    m = len(policy.actions) if policy.actions is not None else len(policy.outputs)
    ids = [i for i, node in enumerate(nodes) if type(node) is not Split]
    bias = np.zeros((len(ids), m))
    slots = max(
        (len(o.terms) for node in nodes if isinstance(node, LinearLeaf) for o in node.outputs),
        default=0,
    )
    sf = np.zeros((len(ids), m, slots), dtype=np.intp)
    sc = np.zeros((len(ids), m, slots))
    su = np.zeros((len(ids), m, slots), dtype=bool)
    none: tuple[Terms, ...] = ((),) * m
    terms: list[tuple[Terms, ...]] = []
    values = [node.values for node in nodes if type(node) is ConstantLeaf]
    if len(values) == len(ids) and ids:  # constant leaves only (e.g. scikit-learn trees)
        bias[:] = values
        terms = [none] * len(ids)
    else:
        for r, node_id in enumerate(ids):
            node = nodes[node_id]
            if isinstance(node, ConstantLeaf):
                bias[r] = node.values
            elif isinstance(node, CategoricalLeaf):
                bias[r] = node.probs
            elif isinstance(node, LinearLeaf):
                for j, out in enumerate(node.outputs):
                    bias[r, j] = out.bias
                    for s, term in enumerate(out.terms):
                        sf[r, j, s], sc[r, j, s], su[r, j, s] = term.feature, term.coef, True
            terms.append(
                tuple(tuple((t.feature, float(t.coef)) for t in out.terms) for out in node.outputs)
                if isinstance(node, LinearLeaf)
                else none
            )
    return LeafTable(
        np.array(ids, dtype=np.intp),
        {k: r for r, k in enumerate(ids)},
        bias,
        tuple(terms),
        sf,
        sc,
        su,
        len(policy.inputs),
    )
