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

from dataclasses import dataclass

import numpy as np

from icct.ir import Box, IRError, Policy, evaluate, leaf_index
from icct.ir.boxes import Bounds

from .floats import nearest_to_zero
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
    neutral = np.vectorize(nearest_to_zero)(reg.lo, reg.hi) if reg.lo.size else reg.lo
    x = np.where(c > 0, reg.hi, np.where(c < 0, reg.lo, neutral))
    open_end = ((c > 0) & reg.open_high) | ((c < 0) & reg.open_low)
    return x, open_end.any(axis=1)


def _extreme(policy: Policy, reg: Regions, j: int, upward: bool) -> Extreme:
    X, open_end = vertices(reg, j, upward)
    reached = leaf_index(policy, X)
    if not np.array_equal(reached, reg.leaf):
        raise RuntimeError("a leaf-box vertex routed to another leaf (please report)")
    y = evaluate(policy, X)[:, j]
    # NaN (overflow, inf - inf, inside a leaf) wins: the deployed output is NaN there.
    # Otherwise the first extreme, i.e. the lowest leaf id on ties.
    nan = np.flatnonzero(np.isnan(y))
    r = int(nan[0]) if nan.size else int(np.argmax(y) if upward else np.argmin(y))
    return Extreme(float(y[r]), tuple(float(v) for v in X[r]), int(reg.leaf[r]),
                   bool(open_end[r]))


def output_range(policy: Policy, box: Box | Bounds | None = None) -> tuple[OutputRange, ...]:
    """Exact min and max of every deployed output over ``box`` ∩ the declared domain.

    ``box`` is a Box or a mapping name -> (low, high) (closed, None = unbounded). Each bound
    comes with an input attaining it and the leaf it reaches. IRError for a discrete policy
    (see ``reachable_actions``) or a box that does not meet the domain.
    """
    if policy.is_discrete:
        raise IRError("a discrete policy has no continuous outputs to bound; "
                      "use reachable_actions (or `icct bounds`, which lists the actions)")
    reg = regions(policy, box)
    return tuple(OutputRange(out.name, _extreme(policy, reg, j, False),
                             _extreme(policy, reg, j, True))
                 for j, out in enumerate(policy.outputs))


def reachable_actions(policy: Policy,
                      box: Box | Bounds | None = None) -> tuple[ActionWitness, ...]:
    """Every action a discrete policy deploys somewhere in ``box`` ∩ domain, in action order,
    each with an input taking it (the first leaf, by node id, that deploys it)."""
    if not policy.is_discrete:
        raise IRError("reachable_actions is for discrete policies; use output_range")
    reg = regions(policy, box)
    X = np.vectorize(nearest_to_zero)(reg.lo, reg.hi) if reg.lo.size else reg.lo
    actions = evaluate(policy, X) if len(reg) else np.zeros(0, dtype=np.intp)
    found: dict[int, ActionWitness] = {}
    for r, a in enumerate(actions.tolist()):
        if a not in found:
            found[a] = ActionWitness(policy.actions[a], tuple(float(v) for v in X[r]),  # type: ignore[index]
                                     int(reg.leaf[r]))
    return tuple(found[a] for a in sorted(found))
