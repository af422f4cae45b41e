"""Each leaf's region as float64 bounds, and its outputs as dense linear forms.

A leaf's region is the exact box of inputs reaching it (icct.ir.leaf_boxes). Inputs are
float64, so the inputs in an interval with an open end are exactly those in the closed
interval between its extreme doubles: every analysis works on those closed float bounds,
and a bound found at a vertex is attained by a real float64 input. ``open_low``/
``open_high`` remember where such an end came from an open (strict) split, because in
real arithmetic the bound there is a supremum, not attained.

The leaves of the declared domain are found once per policy (a walk over the tree, level
by level with numpy for bushy trees) and kept as arrays; the leaves of any box inside the
domain are then those arrays clipped to the box, which is the same as walking the tree
with the box (a leaf's box is the intersection of its path's constraints with the region,
and intersection does not depend on the order it is taken in).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, TypeVar

import numpy as np

from icct.ir import (
    Box,
    Policy,
    Split,
    domain_box,
    leaf_table,
)
from icct.ir.boxes import Bounds

_CACHE_SIZE = 16  # regions kept per policy
_INF = math.inf
T = TypeVar("T")
_BUSHY = 32  # the level-by-level walk is used when nodes >= _BUSHY * depth
_MAX_LEVELS = 1024  # ... and the tree is at most this deep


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


class FloatBox(NamedTuple):
    """A box as the float64 bounds of each input (n,) and whether each end is open."""

    lo: np.ndarray
    hi: np.ndarray
    open_low: np.ndarray
    open_high: np.ndarray


def regions(policy: Policy, box: Box | Bounds | None = None) -> Regions:
    """Every leaf reached from ``box`` ∩ domain, with its float bounds and linear form.

    IRError when ``box`` does not meet the declared domain. Cached on the policy per region
    (policies are immutable), so repeated queries on one region pay for it once."""
    if box is None:  # the declared domain: kept apart, without building its Box each time
        return policy.memo("verify.domain_regions", lambda: _regions(policy, domain_box(policy)))
    region = domain_box(policy, box)
    cache: dict[Box, Regions] = policy.memo("verify.regions", dict)
    if region not in cache:
        if region == domain_box(policy):
            found = regions(policy)
        else:
            found = restrict(regions(policy), float_box(region))
        if len(cache) >= _CACHE_SIZE:
            cache.pop(next(iter(cache)))
        cache[region] = found
    return cache[region]


def per_region(
    policy: Policy,
    name: str,
    reg: Regions,
    key: tuple[object, ...],
    build: Callable[[], T],
    keep: int,
) -> T:
    """``build()``, kept on the policy under ``name`` per region and ``key`` (the last
    ``keep`` of them). Regions are told apart by identity: a region that is gone may leave
    its id to another, so the region itself is kept beside the value and compared."""
    cache: dict[tuple[int, tuple[object, ...]], tuple[Regions, T]] = policy.memo(name, dict)
    found = cache.get((id(reg), key))
    if found is None or found[0] is not reg:
        if len(cache) >= keep:
            cache.pop(next(iter(cache)))
        found = cache[(id(reg), key)] = (reg, build())
    return found[1]


def float_box(region: Box) -> FloatBox:
    """The float64 bounds of a box (an interval holding no double gives lo > hi)."""
    lo, hi, olo, ohi = [], [], [], []
    for iv in region:
        a, b = iv.float_bounds()
        lo.append(a)
        hi.append(b)
        olo.append(not iv.low_closed and math.isfinite(iv.low))
        ohi.append(not iv.high_closed and math.isfinite(iv.high))
    return FloatBox(
        np.array(lo, dtype=np.float64),
        np.array(hi, dtype=np.float64),
        np.array(olo, dtype=bool),
        np.array(ohi, dtype=bool),
    )


class BoxLists(NamedTuple):
    """A ``FloatBox`` as Python sequences, for code that reads one double at a time."""

    lo: Sequence[float]
    hi: Sequence[float]
    open_low: Sequence[bool]
    open_high: Sequence[bool]


def region_box(policy: Policy, box: Box | Bounds | None = None) -> FloatBox:
    """``float_box(domain_box(policy, box))``: the box ∩ the declared domain, without
    building Interval objects when ``box`` is a mapping name -> (low, high) of plain
    numbers (the common case, and the one a loop over many boxes pays for). Anything that
    fast path is unsure of (unknown names, bad pairs, a box missing the domain) goes
    through ``domain_box``, which raises the same IRError it always has."""
    dom = _domain_bounds(policy)
    if box is None:
        return dom
    ends = _closed_ends(policy, box)
    if ends is None:
        return float_box(domain_box(policy, box))
    return FloatBox(np.array(ends[0]), np.array(ends[1]), dom.open_low, dom.open_high)


def region_lists(policy: Policy, box: Box | Bounds | None = None) -> BoxLists:
    """``region_box`` as Python sequences (the same doubles and flags)."""
    dom = policy.memo(
        "verify.domain_lists", lambda: BoxLists(*(tuple(a.tolist()) for a in region_box(policy)))
    )
    if box is None:
        return dom
    ends = _closed_ends(policy, box)
    if ends is None:
        return BoxLists(*(a.tolist() for a in float_box(domain_box(policy, box))))
    return BoxLists(ends[0], ends[1], dom.open_low, dom.open_high)


def _closed_ends(policy: Policy, box: Box | Bounds) -> tuple[list[float], list[float]] | None:
    """The low and high doubles of ``box`` ∩ the declared domain when ``box`` is a mapping
    of names to pairs of finite numbers or None (closed ends: the domain's open flags
    stay), the domain's end (and sign of zero) on ties; None for anything else."""
    if not isinstance(box, Mapping):
        return None
    dom = region_lists(policy)
    lo, hi = list(dom.lo), list(dom.hi)
    index = _input_index(policy)
    for name, bounds in box.items():
        i = index.get(name)
        if i is None:
            return None
        if type(bounds) is tuple and len(bounds) == 2:  # the common case, checked inline
            a, b = bounds
            if not (type(a) is float and type(b) is float and -_INF < a <= b < _INF):
                ends = _ends(bounds)
                if ends is None:
                    return None
                a, b = ends
        else:
            ends = _ends(bounds)
            if ends is None:
                return None
            a, b = ends
        if a is not None and a > lo[i]:
            lo[i] = a
        if b is not None and b < hi[i]:
            hi[i] = b
        if lo[i] > hi[i]:
            return None
    return lo, hi


def _ends(bounds: Any) -> tuple[float | None, float | None] | None:
    """A pair of finite floats or None, low <= high; None for anything else."""
    try:
        a, b = bounds
    except (TypeError, ValueError):
        return None
    if not (a is None or type(a) in (float, int)) or not (b is None or type(b) in (float, int)):
        return None
    try:
        fa = None if a is None else float(a)
        fb = None if b is None else float(b)
    except OverflowError:
        return None
    if (fa is not None and not (math.isfinite(fa) and fa == a)) or (
        fb is not None and not (math.isfinite(fb) and fb == b)
    ):
        return None  # not finite, or an integer float64 cannot hold: domain_box names it
    a, b = fa, fb
    if a is not None and b is not None and a > b:
        return None
    return a, b


def _input_index(policy: Policy) -> dict[str, int]:
    return policy.memo(
        "verify.input_index", lambda: {inp.name: i for i, inp in enumerate(policy.inputs)}
    )


def _domain_bounds(policy: Policy) -> FloatBox:
    return policy.memo("verify.domain_bounds", lambda: _read_only(float_box(domain_box(policy))))


def _read_only(box: FloatBox) -> FloatBox:
    for a in box:
        a.setflags(write=False)  # shared through the policy's memo
    return box


def meets(reg: Regions, box: FloatBox) -> np.ndarray:
    """Rows of ``reg`` whose leaf box holds a double of ``box`` (ascending)."""
    if not (box.lo <= box.hi).all():
        return np.zeros(0, dtype=np.intp)
    return np.flatnonzero(((reg.lo <= box.hi) & (reg.hi >= box.lo)).all(axis=1))


def clip_rows(reg: Regions, rows: np.ndarray, box: FloatBox) -> FloatBox:
    """The leaf boxes of ``rows`` intersected with ``box``: (K, n) bounds and open flags.

    An end shared by the two is open only if it is open in both (the double there is
    attained if either attains it), as in ``Interval.intersect`` and the tree walk."""
    lo, hi = reg.lo[rows], reg.hi[rows]
    olo, ohi = reg.open_low[rows], reg.open_high[rows]
    # the box's end on ties, as walking the tree from the box keeps it (-0.0 vs 0.0)
    new_lo = np.where(lo > box.lo, lo, box.lo)
    new_hi = np.where(hi < box.hi, hi, box.hi)
    new_olo = np.where(lo > box.lo, olo, np.where(box.lo > lo, box.open_low, olo & box.open_low))
    new_ohi = np.where(hi < box.hi, ohi, np.where(box.hi < hi, box.open_high, ohi & box.open_high))
    return FloatBox(new_lo, new_hi, new_olo, new_ohi)


def restrict(reg: Regions, box: FloatBox) -> Regions:
    """The regions of ``box`` (inside the region of ``reg``) from those of ``reg``."""
    rows = meets(reg, box)
    clipped = clip_rows(reg, rows, box)
    arrays = (reg.leaf[rows], *clipped, reg.bias[rows], reg.coef[rows])
    for a in arrays:
        a.setflags(write=False)  # shared through the cache
    return Regions(*arrays, tuple(reg.terms[r] for r in rows.tolist()))


def leaf_float_bounds(
    policy: Policy, region: Box
) -> tuple[list[int], np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The leaves some double of ``region`` reaches, in node order, with each leaf's smallest
    and largest double per input and whether that end comes from a strict (open) split.

    The same sets as ``icct.ir.leaf_boxes`` (the tests hold them equal), computed on the
    doubles directly: ``x <= t`` bounds the true side by t and the false side by the double
    after t; ``x < t`` the true side by the double before t and the false side by t.
    Bushy trees are walked level by level over arrays, deep thin ones node by node (the
    tests hold the two walks equal).
    """
    start = float_box(region)
    if not (start.lo <= start.hi).all():
        return _as_arrays([], len(start.lo))
    # bushy trees have few levels; a thin deep one (a chain) is cheaper node by node
    found = _walk_levels(
        node_arrays(policy), start, min(_MAX_LEVELS, max(64, len(policy.nodes) // _BUSHY))
    )
    return found if found is not None else _walk_nodes(policy, start)


class NodeArrays(NamedTuple):
    feature: np.ndarray  # (N,) intp, -1 for leaves
    cut_hi: np.ndarray  # (N,) the true side's largest double
    cut_lo: np.ndarray  # (N,) the false side's smallest double
    strict: np.ndarray  # (N,) bool: op "<"
    true: np.ndarray  # (N,) intp
    false: np.ndarray  # (N,) intp


def node_arrays(policy: Policy) -> NodeArrays:
    """The splits as arrays indexed by node id, built once per policy."""
    return policy.memo("verify.node_arrays", lambda: _build_node_arrays(policy))


def _build_node_arrays(policy: Policy) -> NodeArrays:
    nodes = policy.nodes
    ids = [i for i, node in enumerate(nodes) if type(node) is Split]
    splits = [node for node in nodes if type(node) is Split]
    feature = np.full(len(nodes), -1, dtype=np.intp)
    true, false = np.zeros(len(nodes), dtype=np.intp), np.zeros(len(nodes), dtype=np.intp)
    t, strict = np.zeros(len(nodes)), np.zeros(len(nodes), dtype=bool)
    if splits:
        feature[ids] = [s.feature for s in splits]
        true[ids] = [s.true for s in splits]
        false[ids] = [s.false for s in splits]
        t[ids] = [s.threshold for s in splits]
        strict[ids] = [s.op == "<" for s in splits]
    cut_hi = np.where(strict, np.nextafter(t, -np.inf), t)
    cut_lo = np.where(strict, t, np.nextafter(t, np.inf))
    return NodeArrays(feature, cut_hi, cut_lo, strict, true, false)


def _walk_levels(
    a: NodeArrays,
    start: FloatBox,
    max_levels: int | None = None,
) -> tuple[list[int], np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """The float walk over a whole level of the tree at a time (every array op is
    elementwise, so each leaf gets exactly the bounds the node-by-node walk gives); None
    when the tree is deeper than ``max_levels`` (thin trees are walked node by node)."""
    n = len(start.lo)
    node = np.zeros(1, dtype=np.intp)
    lo, hi = start.lo[None].copy(), start.hi[None].copy()
    olo, ohi = start.open_low[None].copy(), start.open_high[None].copy()
    found: list[tuple[np.ndarray, ...]] = []
    levels = 0
    while len(node):
        levels += 1
        if max_levels is not None and levels > max_levels:
            return None
        g = a.feature[node]
        leaf = g < 0
        if leaf.any():
            found.append((node[leaf], lo[leaf], hi[leaf], olo[leaf], ohi[leaf]))
        split = np.flatnonzero(~leaf)
        if not len(split):
            break
        node, g = node[split], g[split]
        lo, hi, olo, ohi = lo[split], hi[split], olo[split], ohi[split]
        rows = np.arange(len(node))
        strict, cut_lo, cut_hi = a.strict[node], a.cut_lo[node], a.cut_hi[node]
        lo_g, hi_g, olo_g, ohi_g = lo[rows, g], hi[rows, g], olo[rows, g], ohi[rows, g]
        # false side: x >= cut_lo
        f_ok = cut_lo <= hi_g
        f_lo = np.where(cut_lo > lo_g, cut_lo, lo_g)  # max() keeping lo_g on ties (±0)
        f_open = np.where(f_lo > cut_lo, olo_g, np.where(f_lo > lo_g, ~strict, olo_g & ~strict))
        # true side: x <= cut_hi
        t_ok = lo_g <= cut_hi
        t_hi = np.where(cut_hi < hi_g, cut_hi, hi_g)
        t_open = np.where(t_hi < cut_hi, ohi_g, np.where(t_hi < hi_g, strict, ohi_g & strict))
        fr, tr = np.flatnonzero(f_ok), np.flatnonzero(t_ok)
        new_lo = np.concatenate([lo[fr], lo[tr]])
        new_hi = np.concatenate([hi[fr], hi[tr]])
        new_olo = np.concatenate([olo[fr], olo[tr]])
        new_ohi = np.concatenate([ohi[fr], ohi[tr]])
        k_f, k_t = np.arange(len(fr)), np.arange(len(fr), len(fr) + len(tr))
        new_lo[k_f, g[fr]], new_olo[k_f, g[fr]] = f_lo[fr], f_open[fr]
        new_hi[k_t, g[tr]], new_ohi[k_t, g[tr]] = t_hi[tr], t_open[tr]
        node = np.concatenate([a.false[node[fr]], a.true[node[tr]]])
        lo, hi, olo, ohi = new_lo, new_hi, new_olo, new_ohi
    if not found:
        return _as_arrays([], n)
    ids = np.concatenate([f[0] for f in found])
    order = np.argsort(ids, kind="stable")
    parts = [np.concatenate([f[k] for f in found])[order] for k in (1, 2, 3, 4)]
    return ids[order].tolist(), parts[0], parts[1], parts[2], parts[3]


def _walk_nodes(
    policy: Policy, start: FloatBox
) -> tuple[list[int], np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    lo, hi = start.lo.tolist(), start.hi.tolist()
    olo, ohi = start.open_low.tolist(), start.open_high.tolist()
    found: list[tuple[int, list[float], list[float], list[bool], list[bool]]] = []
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
            o = (
                olo[g]
                if new_lo > cut_lo
                else (not strict if new_lo > lo[g] else olo[g] and not strict)
            )
            stack.append((node.false, g, new_lo, hi[g], o, ohi[g]))
        if lo[g] <= cut_hi:
            new_hi = min(hi[g], cut_hi)
            o = ohi[g] if new_hi < cut_hi else (strict if new_hi < hi[g] else ohi[g] and strict)
            stack.append((node.true, g, lo[g], new_hi, olo[g], o))
    found.sort(key=lambda leaf: leaf[0])
    return _as_arrays(found, len(lo))


def _as_arrays(
    found: list[tuple[int, list[float], list[float], list[bool], list[bool]]], n: int
) -> tuple[list[int], np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    ids = [leaf[0] for leaf in found]
    shape = (len(found), n)
    arrays = [
        np.array([leaf[k] for leaf in found], dtype=np.float64 if k < 3 else bool).reshape(shape)
        for k in (1, 2, 3, 4)
    ]
    return ids, arrays[0], arrays[1], arrays[2], arrays[3]


def _regions(policy: Policy, region: Box) -> Regions:
    ids, lo, hi, open_low, open_high = leaf_float_bounds(policy, region)
    forms = leaf_table(policy)
    rows = np.array([forms.row[i] for i in ids], dtype=np.intp)
    arrays = (
        np.array(ids, dtype=np.intp),
        lo,
        hi,
        open_low,
        open_high,
        forms.bias[rows],
        forms.coef[rows],
    )
    for a in arrays:
        a.setflags(write=False)  # shared through the cache
    return Regions(*arrays, tuple(forms.terms[r] for r in rows.tolist()))
