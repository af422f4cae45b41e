"""Exact output bounds over an input box, and the actions a discrete policy can take there.

Within one leaf the deployed output is a non-decreasing function of each input whose
coefficient is positive and non-increasing in each whose coefficient is negative — also in
float64, because the leaf sum is evaluated left to right with each input appearing once,
float addition and multiplication are monotone, and so is every transform (see
``verify.rounding``). So the leaf's maximum over its float box is attained at the vertex the
signs pick, and the policy's maximum is the largest of those; the same for the minimum.
The value reported is the reference evaluator's output at that vertex: exact for what the
controller computes, not an estimate in real arithmetic.

Many boxes (``output_ranges``) are answered from the leaf arrays of the declared domain,
built once per policy: the leaves a box meets, their boxes clipped to it, and each leaf's
value at its sign-picked vertex, computed with the reference evaluator's own float
operations over all met leaves at once. Only a ``tanh_affine`` output over many leaves
takes an estimate (numpy's tanh), and then only to choose the few leaves that can hold the
extreme, whose outputs are computed exactly. A tree of at most 64 leaves (and 512 leaf
terms), once asked for more than a few boxes, takes the same steps one Python float at a
time, by code generated for the policy (``verify.few_leaves``: numpy's cost per call is
more than the arithmetic there), and its witnesses are replayed by the evaluator's list
form (``evaluate_row_outputs``). Every witness is replayed on the reference evaluator. Where
some leaf sum can be inf − inf (huge or unbounded domains), each box is answered leaf
region by leaf region instead (``nan_witness``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from icct.ir import (
    Box,
    IRError,
    Policy,
    Transform,
    apply_transform,
    evaluate,
    evaluate_in_leaves,
    evaluate_row_outputs,
    leaf_index,
    leaf_table,
)
from icct.ir.boxes import Bounds
from icct.ir.floats import DBL_MAX

from . import few_leaves
from .regions import (
    FloatBox,
    Regions,
    clip_rows,
    meets,
    region_box,
    region_lists,
    regions,
)

METHOD = "leaf boxes (exact)"
_EXACT_ROWS = 64  # up to this many leaves, tanh_affine outputs are computed exactly for all
_TANH_TOLERANCE = 1e-9  # |numpy tanh estimate − deployed output| allowed, per output scale
_CHUNK_ELEMENTS = 1 << 22  # boxes × leaves × inputs compared in one array operation
_SMALL_LEAVES = 64  # up to this many domain leaves, a box is answered in Python floats


@dataclass(frozen=True)
class Extreme:
    """An attained bound of one output: its value, an input attaining it, and its leaf."""

    value: float
    witness: tuple[float, ...]
    leaf: int
    open_end: bool  # attained next to an open (strict) end: in real arithmetic a sup/inf


@dataclass(frozen=True)
class OutputRange:
    """The exact min and max of one deployed output over a region."""

    output: str
    min: Extreme
    max: Extreme
    method: str = METHOD


@dataclass(frozen=True)
class ActionWitness:
    """An action a discrete policy takes somewhere in a region, with an input and leaf."""

    action: str
    witness: tuple[float, ...]
    leaf: int


def vertices(reg: Regions, j: int, upward: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per leaf, the vertex of its float box maximizing (``upward``) or minimizing output j,
    and whether that vertex uses an open end. Coordinates without influence are the box
    point nearest zero."""
    c = reg.coef[:, j, :]
    if not upward:
        c = -c
    x = np.where(c > 0, reg.hi, np.where(c < 0, reg.lo, np.clip(0.0, reg.lo, reg.hi)))
    open_end = ((c > 0) & reg.open_high) | ((c < 0) & reg.open_low)
    return x, open_end.any(axis=1)


def nan_witness(reg: Regions, j: int) -> tuple[int, np.ndarray] | None:
    """A leaf row and an input of its box where output j's leaf sum is inf − inf = NaN, or
    None when it is finite or ±inf everywhere.

    The sum runs left to right, each input once, so the prefix sums range over
    [s_min, s_max] (taken at the prefix's extreme vertices) independently of the next term:
    NaN is possible exactly when one side of the prefix reaches an infinity the next term
    can cancel."""
    with np.errstate(over="ignore"):
        reach = np.abs(reg.coef[:, j, :]) * np.maximum(np.abs(reg.lo), np.abs(reg.hi))
    # below this no product or partial sum of the at most n terms can overflow
    safe = DBL_MAX / (2 * reg.coef.shape[2] + 2)
    for r in np.flatnonzero((reach >= safe).any(axis=1)).tolist():
        terms = reg.terms[r][j]
        lo, hi = reg.lo[r], reg.hi[r]
        top = np.clip(0.0, lo, hi)  # the prefix at its maximum, and at its minimum
        bottom = top.copy()
        s_max = s_min = float(reg.bias[r, j])
        for f, c in terms:
            a, b = float(lo[f]), float(hi[f])  # Python floats: overflow is inf, silently
            t_max, t_min = (c * b, c * a) if c > 0 else (c * a, c * b)
            if s_max == math.inf and t_min == -math.inf:
                x = top.copy()
                x[f] = lo[f] if c > 0 else hi[f]
                return r, x
            if s_min == -math.inf and t_max == math.inf:
                x = bottom.copy()
                x[f] = hi[f] if c > 0 else lo[f]
                return r, x
            s_max, s_min = s_max + t_max, s_min + t_min
            top[f], bottom[f] = (hi[f], lo[f]) if c > 0 else (lo[f], hi[f])
    return None


def output_range(policy: Policy, box: Box | Bounds | None = None) -> tuple[OutputRange, ...]:
    """Exact min and max of every deployed output over ``box`` ∩ the declared domain.

    ``box`` is a Box or a mapping name -> (low, high) (closed, None = unbounded). Each bound
    comes with an input attaining it and the leaf it reaches. Where the deployed output can be
    NaN somewhere in the region (inf − inf in a leaf sum, on huge or unbounded domains),
    both bounds are NaN with an input giving it. IRError for a discrete policy
    (see ``reachable_actions``) or a box that does not meet the domain.
    """
    return output_ranges(policy, (box,))[0]


def output_ranges(
    policy: Policy,
    boxes: Iterable[Box | Bounds | None],
) -> list[tuple[OutputRange, ...]]:
    """``output_range`` of each box, answered together from the domain's leaf arrays (the
    same results, bit for bit, as one ``output_range`` call per box)."""
    if policy.is_discrete:
        raise IRError(
            "a discrete policy has no continuous outputs to bound; "
            "use reachable_actions (or `icct bounds`, which lists the actions)"
        )
    boxes = list(boxes)
    dom = regions(policy)
    if not all(nan_free(policy)):  # some leaf sum may be inf − inf: region by region
        return [_region_ranges(policy, regions(policy, box)) for box in boxes]
    if len(dom) <= _SMALL_LEAVES and few_leaves.worth_it(policy, dom, len(boxes)):
        bounds = [few_leaves.picks(policy, dom, region_lists(policy, box)) for box in boxes]
        return _small_replay(policy, bounds)
    fbs = [region_box(policy, box) for box in boxes]
    if _slots(policy, dom).coef.shape[2] == 0:  # constant leaves: all boxes at once
        return _replay(policy, _constant_picks(policy, dom, fbs))
    return _replay(policy, [_box_picks(policy, dom, fb) for fb in fbs])


def _constant_picks(policy: Policy, dom: Regions, fbs: list[FloatBox]) -> list[list[_Pick]]:
    """``_box_picks`` for leaves without terms, every box of a chunk in one array pass:
    each output's deployed leaf values (computed once), masked by which leaves meet each
    box; the first extreme row is the lowest leaf id, as ``_best`` picks it."""
    m = len(policy.outputs)
    Y = _constant_outputs(policy, dom)
    out: list[list[_Pick]] = []
    L, n = dom.lo.shape
    step = max(1, _CHUNK_ELEMENTS // max(1, L * n))
    for start in range(0, len(fbs), step):
        part = fbs[start : start + step]
        blo = np.array([fb.lo for fb in part]).reshape(len(part), n)
        bhi = np.array([fb.hi for fb in part]).reshape(len(part), n)
        empty = ~(blo <= bhi).all(axis=1)
        meet = np.all((dom.lo[None] <= bhi[:, None]) & (dom.hi[None] >= blo[:, None]), axis=2)
        meet[empty] = False
        rows = []  # (B, 2m): the min of each output, then the max
        for upward in (False, True):
            for j in range(m):
                fill = -np.inf if upward else np.inf
                masked = np.where(meet, Y[:, j], fill)
                rows.append(np.argmax(masked, axis=1) if upward else np.argmin(masked, axis=1))
        R = np.stack(rows, axis=1)
        # each pick's leaf box clipped to its box (the box's end on ties, as clip_rows)
        lo, hi = dom.lo[R], dom.hi[R]
        lo = np.where(lo > blo[:, None], lo, blo[:, None])
        hi = np.where(hi < bhi[:, None], hi, bhi[:, None])
        X = np.clip(0.0, lo, hi)  # no coefficient: the point nearest zero
        leaves = dom.leaf[R].tolist()
        out += [
            [_Pick(k % m, k >= m, X[b, k], leaves[b][k], False) for k in range(2 * m)]
            for b in range(len(part))
        ]
    return out


def _small_replay(
    policy: Policy, pending: list[list[few_leaves.Bound]]
) -> list[tuple[OutputRange, ...]]:
    """``_replay`` for the bounds of ``verify.few_leaves`` (per box, the minima in output
    order, then the maxima): every witness through the reference evaluator's few-rows
    path (``evaluate_row_outputs``)."""
    m = len(policy.outputs)
    leaves, values = evaluate_row_outputs(
        policy,
        [w for item in pending for _, w, _ in item],
        [i % m for item in pending for i in range(len(item))],
    )
    names = _output_names(policy)
    out: list[tuple[OutputRange, ...]] = []
    k = 0
    for item in pending:
        ext = []
        for leaf, w, open_end in item:
            v = values[k]
            if leaves[k] != leaf or math.isnan(v):
                raise RuntimeError("a bound's witness failed its replay (please report)")
            ext.append(Extreme(v, tuple(w), leaf, open_end))
            k += 1
        out.append(tuple(OutputRange(name, ext[j], ext[j + m]) for j, name in enumerate(names)))
    return out


def _output_names(policy: Policy) -> tuple[str, ...]:
    return policy.memo("verify.output_names", lambda: policy.output_names)


def _ranges(
    policy: Policy,
    pending: list[list[_Pick]],
    values: list[float],
    witnesses: list[tuple[float, ...]],
) -> list[tuple[OutputRange, ...]]:
    """Each box's ranges from its picks and their replayed values (in pick order)."""
    names = _output_names(policy)
    out: list[tuple[OutputRange, ...]] = []
    k = 0
    for item in pending:
        ext: dict[tuple[int, bool], Extreme] = {}
        for p in item:
            ext[p.output, p.upward] = Extreme(values[k], witnesses[k], p.leaf, p.open_end)
            k += 1
        out.append(
            tuple(OutputRange(name, ext[j, False], ext[j, True]) for j, name in enumerate(names))
        )
    return out


def _constant_outputs(policy: Policy, dom: Regions) -> np.ndarray:
    """(L, m) each domain row's deployed outputs when no leaf has terms (cached)."""

    def build() -> np.ndarray:
        values = dom.bias.copy()
        for j, out in enumerate(policy.outputs):
            values[:, j] = apply_transform(out.transform, values[:, j])
        return values

    return policy.memo("verify.constant_outputs", build)


@dataclass(frozen=True)
class _Pick:
    """One bound found by ``_box_picks``, before its replay."""

    output: int
    upward: bool
    witness: np.ndarray
    leaf: int
    open_end: bool


def _box_picks(policy: Policy, dom: Regions, fb: FloatBox) -> list[_Pick]:
    rows = meets(dom, fb)
    forms = _slots(policy, dom)
    linear = forms.coef.shape[2] > 0
    # constant leaves need no clipped boxes but for the witnesses; linear ones for the values
    box = clip_rows(dom, rows, fb) if linear else None
    sub = None if len(rows) == len(dom) else rows
    m = len(policy.outputs)
    u = _vertex_values(forms, sub, box)
    best: list[tuple[int, bool, int]] = []  # (output, upward, row)
    for j, out in enumerate(policy.outputs):
        lowest, highest = _best(out.transform, u[0, :, j], u[1, :, j])
        best += [(j, False, lowest), (j, True, highest)]
    best.sort(key=lambda b: b[1])  # the minima first, then the maxima
    # the 2m witnesses at once: each pick's vertex of its clipped leaf box
    r = np.array([b[2] for b in best], dtype=np.intp)
    outs = np.array([b[0] for b in best], dtype=np.intp)
    sign = np.repeat([-1.0, 1.0], m)[:, None]
    c = sign * dom.coef[rows[r], outs]
    picked = clip_rows(dom, rows[r], fb)
    lo, hi = picked.lo, picked.hi
    X = np.where(c > 0, hi, np.where(c < 0, lo, np.clip(0.0, lo, hi)))
    open_end = (((c > 0) & picked.open_high) | ((c < 0) & picked.open_low)).any(axis=1)
    leaves = dom.leaf[rows[r]].tolist()
    return [_Pick(jj, up, X[k], leaves[k], bool(open_end[k])) for k, (jj, up, _) in enumerate(best)]


@dataclass(frozen=True)
class _Slots:
    """Each domain row's terms in stored order (see ``LeafTable``), with their signs."""

    bias: np.ndarray  # (L, m)
    coef: np.ndarray  # (L, m, S)
    feature: np.ndarray  # (L, m, S)
    used: np.ndarray  # (L, m, S)
    positive: np.ndarray  # (L, m, S) coef > 0
    negative: np.ndarray  # (L, m, S) coef < 0
    zero: bool  # some used term has a zero coefficient


def _slots(policy: Policy, dom: Regions) -> _Slots:
    def build() -> _Slots:
        table = leaf_table(policy)
        at = table.row
        rows = np.array([at[k] for k in dom.leaf.tolist()], dtype=np.intp)
        coef = table.slot_coef[rows]
        used = table.slot_used[rows]
        return _Slots(
            table.bias[rows],
            coef,
            table.slot_feature[rows],
            used,
            coef > 0,
            coef < 0,
            bool((used & (coef == 0)).any()),
        )

    return policy.memo("verify.domain_slots", build)


def _vertex_values(
    forms: _Slots,
    rows: np.ndarray | None,
    box: FloatBox | None,
) -> np.ndarray:
    """(2, K, m) leaf values at each leaf's vertex of its clipped box that minimizes
    ([0]) and maximizes ([1]) each output (``rows`` of the domain; None: all of them),
    computed with the reference evaluator's float operations: ``bias``, then each term's
    ``coef * x[feature]`` added in stored order. Without terms: the biases (``box`` None)."""

    def take(a: np.ndarray) -> np.ndarray:
        return a if rows is None else a[rows]

    bias = take(forms.bias)
    slots = forms.coef.shape[2]
    if slots == 0 or len(bias) == 0:
        return np.broadcast_to(bias, (2, *bias.shape))
    assert box is not None
    coef, feature, used = take(forms.coef), take(forms.feature), take(forms.used)
    k = np.arange(len(bias))[:, None, None]
    hi, lo = box.hi[k, feature], box.lo[k, feature]
    positive = take(forms.positive)
    x = np.stack([np.where(positive, lo, hi), np.where(positive, hi, lo)])
    if forms.zero:  # a zero coefficient: the point nearest zero, as ``vertices`` picks
        flat = ~positive & ~take(forms.negative)
        x = np.where(flat, np.clip(0.0, box.lo, box.hi)[k, feature], x)
    u = np.stack([bias, bias])
    with np.errstate(invalid="ignore", over="ignore"):
        terms = coef * x
        for s in range(slots):
            np.add(u, terms[..., s], out=u, where=used[..., s])
    return u


def _best(transform: Transform, low_u: np.ndarray, high_u: np.ndarray) -> tuple[int, int]:
    """Rows of the smallest deployed output from the leaf values ``low_u`` and of the
    largest from ``high_u``, the first one on ties (the lowest leaf id)."""
    kind = transform.kind
    if kind == "tanh_affine" and len(low_u) > _EXACT_ROWS:
        return _tanh_best(transform, low_u, False), _tanh_best(transform, high_u, True)
    if kind == "identity":
        return int(np.argmin(low_u)), int(np.argmax(high_u))
    y = apply_transform(transform, np.concatenate([low_u, high_u]))
    return int(np.argmin(y[: len(low_u)])), int(np.argmax(y[len(low_u) :]))


def _tanh_best(transform: Transform, u: np.ndarray, upward: bool) -> int:
    """``_best`` for tanh_affine over many leaves: numpy's tanh picks the few rows that
    can hold the extreme (within ``_TANH_TOLERANCE``), the C library's decides among them."""
    low, high = transform.ends()
    estimate = low + (0.5 * (np.tanh(u) + 1.0)) * (high - low)
    tol = _TANH_TOLERANCE * (abs(low) + abs(high))
    edge = estimate.max() - 2 * tol if upward else estimate.min() + 2 * tol
    cand = np.flatnonzero(estimate >= edge if upward else estimate <= edge)
    y = apply_transform(transform, u[cand])
    if np.abs(y - estimate[cand]).max() <= tol:  # numpy's tanh as close as assumed
        return int(cand[np.argmax(y) if upward else np.argmin(y)])
    y = apply_transform(transform, u)
    return int(np.argmax(y) if upward else np.argmin(y))


def _replay(policy: Policy, pending: list[list[_Pick]]) -> list[tuple[OutputRange, ...]]:
    """Replay every pick on the reference evaluator in one batch and build the ranges."""
    picks = [p for item in pending for p in item]
    if not picks:
        return _ranges(policy, pending, [], [])
    W = np.array([p.witness for p in picks])
    leaves = leaf_index(policy, W)
    if not np.array_equal(leaves, [p.leaf for p in picks]):
        raise RuntimeError("a bound's witness failed its replay (please report)")
    # each witness reaches its leaf: its outputs there are what ``evaluate`` gives it
    values = evaluate_in_leaves(policy, W, leaves)[np.arange(len(picks)), [p.output for p in picks]]
    if np.isnan(values).any():
        raise RuntimeError("a bound's witness failed its replay (please report)")
    return _ranges(policy, pending, values.tolist(), [tuple(w) for w in W.tolist()])


def nan_free(policy: Policy) -> tuple[bool, ...]:
    """Per output: no leaf sum is inf − inf anywhere in the declared domain (so in no box
    of it either: the reach of every prefix only shrinks with the box). Cached."""

    def build() -> tuple[bool, ...]:
        dom = regions(policy)
        return tuple(nan_witness(dom, j) is None for j in range(len(policy.outputs)))

    return policy.memo("verify.nan_free", build)


def _extreme(policy: Policy, reg: Regions, j: int, upward: bool) -> Extreme:
    X, open_end = vertices(reg, j, upward)
    y = evaluate_in_leaves(policy, X, reg.leaf)[:, j]  # each vertex lies in its leaf's box
    # first extreme, i.e. the lowest leaf id on ties (NaN is excluded by nan_witness)
    r = int(np.argmax(y) if upward else np.argmin(y))
    witness = X[r]
    if leaf_index(policy, witness) != reg.leaf[r] or evaluate(policy, witness)[j] != y[r]:
        raise RuntimeError("a bound's witness failed its replay (please report)")
    return Extreme(float(y[r]), tuple(witness.tolist()), int(reg.leaf[r]), bool(open_end[r]))


def _region_ranges(policy: Policy, reg: Regions) -> tuple[OutputRange, ...]:
    """The bounds of every output over the leaves of ``reg``, one output at a time, with
    the NaN witness where a leaf sum can be inf − inf."""
    ranges = []
    for j, out in enumerate(policy.outputs):
        nan = nan_witness(reg, j)
        if nan is not None:  # inf − inf inside the region: no bound is a number
            r, x = nan
            y = float(evaluate(policy, x)[j])
            if not math.isnan(y):
                raise RuntimeError("a NaN witness failed its replay (please report)")
            ext = Extreme(y, tuple(float(v) for v in x), int(reg.leaf[r]), False)
            ranges.append(OutputRange(out.name, ext, ext))
            continue
        ranges.append(
            OutputRange(out.name, _extreme(policy, reg, j, False), _extreme(policy, reg, j, True))
        )
    return tuple(ranges)


def reachable_actions(policy: Policy, box: Box | Bounds | None = None) -> tuple[ActionWitness, ...]:
    """Every action a discrete policy deploys somewhere in ``box`` ∩ domain, in action order,
    each with an input taking it (the first leaf, by node id, that deploys it)."""
    if policy.actions is None:  # continuous
        raise IRError("reachable_actions is for discrete policies; use output_range")
    reg = regions(policy, box)
    X = np.clip(0.0, reg.lo, reg.hi)  # the point of each leaf box nearest zero
    actions = evaluate(policy, X) if len(reg) else np.zeros(0, dtype=np.intp)
    found: dict[int, ActionWitness] = {}
    for r, a in enumerate(actions.tolist()):
        if a not in found:
            found[a] = ActionWitness(
                policy.actions[a],
                tuple(float(v) for v in X[r]),
                int(reg.leaf[r]),
            )
    return tuple(found[a] for a in sorted(found))
