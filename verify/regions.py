"""Each leaf's region as float64 bounds, and its outputs as dense linear forms.

A leaf's region is the exact box of inputs reaching it (icct.ir.leaf_boxes). Inputs are
float64, so the inputs in an interval with an open end are exactly those in the closed
interval between its extreme doubles: every analysis works on those closed float bounds,
and a bound found at a vertex is attained by a real float64 input. ``open_low``/
``open_high`` remember where such an end came from an open (strict) split, because in
real arithmetic the bound there is a supremum, not attained.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from icct.ir import (
    Box,
    CategoricalLeaf,
    ConstantLeaf,
    LinearLeaf,
    Policy,
    Split,
    domain_box,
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


@dataclass(frozen=True)
class _LeafForms:
    """Every leaf's linear form, by leaf position (node order); region-independent."""

    leaf: np.ndarray  # (L,) node ids
    row: dict[int, int]  # node id -> position
    bias: np.ndarray  # (L, m)
    coef: np.ndarray  # (L, m, n)
    terms: tuple[tuple[tuple[tuple[int, float], ...], ...], ...]


def _leaf_forms(policy: Policy) -> _LeafForms:
    cached = policy._cache.get("verify.leaf_forms")
    if cached is not None:
        return cached
    n = len(policy.inputs)
    m = len(policy.actions) if policy.actions is not None else len(policy.outputs)
    ids = [i for i, node in enumerate(policy.nodes) if not isinstance(node, Split)]
    bias, coef = np.zeros((len(ids), m)), np.zeros((len(ids), m, n))
    terms: list[tuple[tuple[tuple[int, float], ...], ...]] = []
    for r, node_id in enumerate(ids):
        node = policy.nodes[node_id]
        if isinstance(node, ConstantLeaf):
            bias[r] = node.values
        elif isinstance(node, CategoricalLeaf):
            bias[r] = node.probs
        elif isinstance(node, LinearLeaf):
            for j, out in enumerate(node.outputs):
                bias[r, j] = out.bias
                for term in out.terms:
                    coef[r, j, term.feature] = term.coef
        terms.append(tuple(tuple((t.feature, float(t.coef)) for t in out.terms)
                           for out in node.outputs) if isinstance(node, LinearLeaf)
                     else ((),) * m)
    forms = _LeafForms(np.array(ids, dtype=np.intp), {k: r for r, k in enumerate(ids)},
                       bias, coef, tuple(terms))
    policy._cache["verify.leaf_forms"] = forms
    return forms


def leaf_float_bounds(policy: Policy, region: Box) -> tuple[list[int], np.ndarray, np.ndarray,
                                                             np.ndarray, np.ndarray]:
    """The leaves some double of ``region`` reaches, in node order, with each leaf's smallest
    and largest double per input and whether that end comes from a strict (open) split.

    The same sets as ``icct.ir.leaf_boxes`` (the tests hold them equal), computed on the
    doubles directly: ``x <= t`` bounds the true side by t and the false side by the double
    after t; ``x < t`` the true side by the double before t and the false side by t.
    """
    lo: list[float] = []
    hi: list[float] = []
    olo: list[bool] = []
    ohi: list[bool] = []
    for iv in region:
        a, b = iv.float_bounds()
        lo.append(a)
        hi.append(b)
        olo.append(not iv.low_closed and math.isfinite(iv.low))
        ohi.append(not iv.high_closed and math.isfinite(iv.high))
    found: list[tuple[int, list[float], list[float], list[bool], list[bool]]] = []
    if any(a > b for a, b in zip(lo, hi, strict=True)):
        return _as_arrays(found, len(lo))
    nodes = policy.nodes
    # entries: (node, feature, low, high, open low, open high): set the feature's bounds,
    # then visit the node; node -1 restores them after both subtrees are done.
    stack: list[tuple[int, int, float, float, bool, bool]] = [(0, -1, 0.0, 0.0, False, False)]
    while stack:
        i, f, a, b, oa, ob = stack.pop()
        if i < 0:
            lo[f], hi[f], olo[f], ohi[f] = a, b, oa, ob
            continue
        if f >= 0:
            stack.append((-1, f, lo[f], hi[f], olo[f], ohi[f]))
            lo[f], hi[f], olo[f], ohi[f] = a, b, oa, ob
        node = nodes[i]
        if not isinstance(node, Split):
            found.append((i, lo.copy(), hi.copy(), olo.copy(), ohi.copy()))
            continue
        g, t = node.feature, float(node.threshold)
        strict = node.op == "<"
        cut_hi = math.nextafter(t, -math.inf) if strict else t  # true side: x <= cut_hi
        cut_lo = t if strict else math.nextafter(t, math.inf)  # false side: x >= cut_lo
        if cut_lo <= hi[g]:
            new_lo = max(lo[g], cut_lo)
            o = olo[g] if new_lo > cut_lo else (not strict if new_lo > lo[g]
                                                 else olo[g] and not strict)
            stack.append((node.false, g, new_lo, hi[g], o, ohi[g]))
        if lo[g] <= cut_hi:
            new_hi = min(hi[g], cut_hi)
            o = ohi[g] if new_hi < cut_hi else (strict if new_hi < hi[g] else ohi[g] and strict)
            stack.append((node.true, g, lo[g], new_hi, olo[g], o))
    found.sort(key=lambda leaf: leaf[0])
    return _as_arrays(found, len(lo))


def _as_arrays(found: list[tuple[int, list[float], list[float], list[bool], list[bool]]],
               n: int) -> tuple[list[int], np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    ids = [leaf[0] for leaf in found]
    shape = (len(found), n)
    arrays = [np.array([leaf[k] for leaf in found], dtype=np.float64 if k < 3 else bool)
              .reshape(shape) for k in (1, 2, 3, 4)]
    return ids, arrays[0], arrays[1], arrays[2], arrays[3]


def _regions(policy: Policy, region: Box) -> Regions:
    ids, lo, hi, open_low, open_high = leaf_float_bounds(policy, region)
    forms = _leaf_forms(policy)
    rows = np.array([forms.row[i] for i in ids], dtype=np.intp)
    arrays = (np.array(ids, dtype=np.intp), lo, hi, open_low, open_high,
              forms.bias[rows], forms.coef[rows])
    for a in arrays:
        a.setflags(write=False)  # shared through the cache
    return Regions(*arrays, tuple(forms.terms[r] for r in rows))
