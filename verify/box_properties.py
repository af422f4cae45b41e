"""Deciding box-shaped properties exactly by leaf boxes (``method="box"``), no solver.

A property whose assumption is a box (a conjunction of bounds on single inputs) and whose
guarantee is a conjunction of bounds on single outputs (or, for a discrete policy, on the
action or single probabilities) is decided by the exact output ranges over that box
(``verify.ranges``): exact for the float64 controller.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

from icct.ir import Box, Interval, Policy
from icct.ir.floats import float_down, float_up

from .expressions import ActionIs, And, Compare, Const, Formula, Or, Var, holds
from .ranges import output_range, reachable_actions
from .regions import regions
from .verdicts import Status

METHOD = "leaf boxes (exact)"


def _single(f: Compare) -> tuple[Var, str, Fraction] | None:
    """``k·v + c op 0`` as ``v op' bound`` (op' one of <=, <, >=, >, ==)."""
    if len(f.lin.terms) != 1:
        return None
    ((var, k),) = f.lin.terms
    bound = -f.lin.const / k
    op = f.op if k > 0 else {"<=": ">=", "<": ">", "==": "=="}[f.op]
    return var, op, bound


def _conjuncts(f: Formula) -> list[Formula]:
    if isinstance(f, And):
        return [c for a in f.args for c in _conjuncts(a)]
    if isinstance(f, Const) and f.value:
        return []
    return [f]


def assumption_box(policy: Policy, region: Box, assume: Formula) -> Box | None:
    """The assumption as a box within the region, or None if it is not box-shaped."""
    ivs = list(region)
    for c in _conjuncts(assume):
        single = _single(c) if isinstance(c, Compare) else None
        if single is None:
            if isinstance(c, Compare) and not c.lin.terms:  # constant comparison
                if holds(c, {}):
                    continue
                return Box(tuple(Interval(1.0, 0.0, True, True) for _ in ivs))
            return None
        (_, i), op, v = single
        if op in ("<=", "<"):
            hi = float_down(v)
            if op == "<" and Fraction(hi) == v:
                hi = math.nextafter(hi, -math.inf)
            bound = Interval(-math.inf, hi, False, True)
        elif op in (">=", ">"):
            lo = float_up(v)
            if op == ">" and Fraction(lo) == v:
                lo = math.nextafter(lo, math.inf)
            bound = Interval(lo, math.inf, True, False)
        else:
            f = float(v)
            bound = (
                Interval(f, f, True, True) if Fraction(f) == v else Interval(1.0, 0.0, True, True)
            )
        ivs[i] = ivs[i].intersect(bound)
    return Box(tuple(ivs))


def box_shaped_guarantee(policy: Policy, guarantee: Formula) -> bool:
    for c in _conjuncts(guarantee):
        if isinstance(c, Compare):
            single = _single(c)
            if single is None or single[0][0] == "x":
                return False
        elif isinstance(c, ActionIs):
            continue
        elif isinstance(c, Or):
            if not all(isinstance(a, ActionIs) and a.positive for a in c.args):
                return False
        else:
            return False
    return True


def _holds_bound(value: float, op: str, bound: Fraction) -> bool:
    if not math.isfinite(value):
        return False
    v = Fraction(value)
    return {"<=": v <= bound, "<": v < bound, ">=": v >= bound, ">": v > bound, "==": v == bound}[
        op
    ]


def decide_box(
    policy: Policy, box: Box, guarantee: Formula
) -> tuple[Status, tuple[float, ...] | None]:
    """Exact verdict from the leaves of ``box``; the counterexample when violated."""
    items = _conjuncts(guarantee)
    if policy.is_discrete:
        return _decide_discrete(policy, box, items)
    ranges = output_range(policy, box)
    for c in items:
        assert isinstance(c, Compare)
        single = _single(c)
        assert single is not None
        (_, j), op, bound = single
        r = ranges[j]
        for ext, ops in ((r.max, ("<=", "<", "==")), (r.min, (">=", ">", "=="))):
            check_op = op if op != "==" else ("<=" if ext is r.max else ">=")
            if op in ops and not _holds_bound(ext.value, check_op, bound):
                return "violated", ext.witness
    return "proved", None


def _decide_discrete(
    policy: Policy, box: Box, items: list[Formula]
) -> tuple[Status, tuple[float, ...] | None]:
    names = policy.actions
    assert names is not None  # a discrete policy
    actions = reachable_actions(policy, box)
    for c in items:
        if isinstance(c, ActionIs | Or):
            allowed = (
                ({c.action} if c.positive else None)
                if isinstance(c, ActionIs)
                else {a.action for a in c.args if isinstance(a, ActionIs)}
            )
            for seen in actions:
                k = names.index(seen.action)
                if allowed is not None:
                    bad = k not in allowed
                else:  # a negated ActionIs
                    bad = isinstance(c, ActionIs) and k == c.action
                if bad:
                    return "violated", seen.witness
            continue
        assert isinstance(c, Compare)
        single = _single(c)
        assert single is not None
        (_, k), op, bound = single
        reg = regions(policy, box)
        for r in range(len(reg)):
            if not _holds_bound(float(reg.bias[r, k]), op, bound):
                x = np.clip(0.0, reg.lo[r], reg.hi[r])
                return "violated", tuple(float(v) for v in x)
    return "proved", None
