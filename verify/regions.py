"""Each leaf's region as float64 bounds, and its outputs as dense linear forms.

A leaf's region is the exact box of inputs reaching it (icct.ir.leaf_boxes). Inputs are
float64, so the inputs in an interval with an open end are exactly those in the closed
interval between its extreme doubles: every analysis works on those closed float bounds,
and a bound found at a vertex is attained by a real float64 input. ``open_low``/
``open_high`` remember where such an end came from an open (strict) split, because in
real arithmetic the bound there is a supremum, not attained.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from icct.ir import (
    Box,
    CategoricalLeaf,
    ConstantLeaf,
    IRError,
    LinearLeaf,
    Policy,
    domain_box,
    leaf_boxes,
)
from icct.ir.boxes import Bounds

_CACHE_SIZE = 16  # regions kept per policy


@dataclass(frozen=True)
class Regions:
    """The leaves some input of a region reaches, as arrays indexed by row (one per leaf)."""

    leaf: np.ndarray  # (L,) node ids, ascending
    lo: np.ndarray  # (L, n) smallest float64 of each input reaching the leaf
    hi: np.ndarray  # (L, n) largest float64
    open_low: np.ndarray  # (L, n) bool: lo is the float just above an open end
    open_high: np.ndarray  # (L, n) bool
    bias: np.ndarray  # (L, m) leaf value at x = 0 (constant leaves: the value); discrete: probs
    coef: np.ndarray  # (L, m, n) coefficient of each input (0 where absent)
    terms: tuple[tuple[tuple[tuple[int, float], ...], ...], ...]  # [leaf][output]: in order

    def __len__(self) -> int:
        return len(self.leaf)


def regions(policy: Policy, box: Box | Bounds | None = None) -> Regions:
    """Every leaf reached from ``box`` ∩ domain, with its float bounds and linear form.

    IRError when ``box`` does not meet the declared domain. Cached on the policy per region
    (policies are immutable), so repeated queries on one region pay for it once."""
    region = domain_box(policy, box)
    cache = policy._cache.setdefault("verify.regions", {})
    if region not in cache:
        if len(cache) >= _CACHE_SIZE:
            cache.pop(next(iter(cache)))
        cache[region] = _regions(policy, region)
    return cache[region]


def _regions(policy: Policy, region: Box) -> Regions:
    boxes = leaf_boxes(policy, region)
    n = len(policy.inputs)
    m = len(policy.actions) if policy.actions is not None else len(policy.outputs)
    L = len(boxes)
    lo, hi = np.empty((L, n)), np.empty((L, n))
    open_low, open_high = np.zeros((L, n), bool), np.zeros((L, n), bool)
    bias, coef = np.zeros((L, m)), np.zeros((L, m, n))
    terms: list[tuple[tuple[tuple[int, float], ...], ...]] = []
    for r, (node_id, leaf_box) in enumerate(boxes.items()):
        for i, iv in enumerate(leaf_box):
            lo[r, i], hi[r, i] = iv.float_bounds()
            open_low[r, i] = not iv.low_closed and np.isfinite(iv.low)
            open_high[r, i] = not iv.high_closed and np.isfinite(iv.high)
        node = policy.nodes[node_id]
        terms.append(tuple(tuple((t.feature, float(t.coef)) for t in out.terms)
                           for out in node.outputs) if isinstance(node, LinearLeaf)
                     else ((),) * m)
        if isinstance(node, ConstantLeaf):
            bias[r] = node.values
        elif isinstance(node, CategoricalLeaf):
            bias[r] = node.probs
        elif isinstance(node, LinearLeaf):
            for j, out in enumerate(node.outputs):
                bias[r, j] = out.bias
                for term in out.terms:
                    coef[r, j, term.feature] = term.coef
        else:  # pragma: no cover - leaf_boxes yields leaves only
            raise IRError(f"node {node_id} is not a leaf")
    arrays = (np.array(list(boxes), dtype=np.intp), lo, hi, open_low, open_high, bias, coef)
    for a in arrays:
        a.setflags(write=False)  # shared through the cache
    return Regions(*arrays, tuple(terms))
