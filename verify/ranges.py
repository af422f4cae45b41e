"""Exact output bounds over an input box, and the actions a discrete policy can take there.

Within one leaf the deployed output is a non-decreasing function of each input whose
coefficient is positive and non-increasing in each whose coefficient is negative — also in
float64, because the leaf sum is evaluated left to right with each input appearing once,
float addition and multiplication are monotone, and so is every transform (see
``verify.floats``). So the leaf's maximum over its float box is attained at the vertex the
signs pick, and the policy's maximum is the largest of those; the same for the minimum.
The value reported is the reference evaluator's output at that vertex: exact for what the
controller computes, not an estimate in real arithmetic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from icct.ir import Box, IRError, Policy, evaluate, evaluate_in_leaves, leaf_index
from icct.ir.boxes import Bounds

from .floats import DBL_MAX
from .regions import Regions, regions

METHOD = "leaf boxes (exact)"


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
    for r in np.flatnonzero((reach >= safe).any(axis=1)):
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


def _extreme(policy: Policy, reg: Regions, j: int, upward: bool) -> Extreme:
    X, open_end = vertices(reg, j, upward)
    y = evaluate_in_leaves(policy, X, reg.leaf)[:, j]  # each vertex lies in its leaf's box
    # first extreme, i.e. the lowest leaf id on ties (NaN is excluded by nan_witness)
    r = int(np.argmax(y) if upward else np.argmin(y))
    witness = X[r]
    if leaf_index(policy, witness) != reg.leaf[r] or evaluate(policy, witness)[j] != y[r]:
        raise RuntimeError("a bound's witness failed its replay (please report)")
    return Extreme(float(y[r]), tuple(witness.tolist()), int(reg.leaf[r]), bool(open_end[r]))


def output_range(policy: Policy, box: Box | Bounds | None = None) -> tuple[OutputRange, ...]:
    """Exact min and max of every deployed output over ``box`` ∩ the declared domain.

    ``box`` is a Box or a mapping name -> (low, high) (closed, None = unbounded). Each bound
    comes with an input attaining it and the leaf it reaches. Where the deployed output can be
    NaN somewhere in the region (inf − inf in a leaf sum, on huge or unbounded domains),
    both bounds are NaN with an input giving it. IRError for a discrete policy
    (see ``reachable_actions``) or a box that does not meet the domain.
    """
    if policy.is_discrete:
        raise IRError("a discrete policy has no continuous outputs to bound; "
                      "use reachable_actions (or `icct bounds`, which lists the actions)")
    reg = regions(policy, box)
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
        ranges.append(OutputRange(out.name, _extreme(policy, reg, j, False),
                                  _extreme(policy, reg, j, True)))
    return tuple(ranges)


def reachable_actions(policy: Policy,
                      box: Box | Bounds | None = None) -> tuple[ActionWitness, ...]:
    """Every action a discrete policy deploys somewhere in ``box`` ∩ domain, in action order,
    each with an input taking it (the first leaf, by node id, that deploys it)."""
    if not policy.is_discrete:
        raise IRError("reachable_actions is for discrete policies; use output_range")
    reg = regions(policy, box)
    X = np.clip(0.0, reg.lo, reg.hi)  # the point of each leaf box nearest zero
    actions = evaluate(policy, X) if len(reg) else np.zeros(0, dtype=np.intp)
    found: dict[int, ActionWitness] = {}
    for r, a in enumerate(actions.tolist()):
        if a not in found:
            found[a] = ActionWitness(policy.actions[a], tuple(float(v) for v in X[r]),  # type: ignore[index]
                                     int(reg.leaf[r]))
    return tuple(found[a] for a in sorted(found))
