"""Deciding properties: exactly by leaf boxes where the shape allows, by z3 otherwise.

A property whose assumption is a box (a conjunction of bounds on single inputs) and whose
guarantee is a conjunction of bounds on single outputs (or, for a discrete policy, on the
action or single probabilities) is decided by the exact output ranges over that box
(``verify.ranges``): no solver, exact for the float64 controller. Everything else goes to
z3 (``verify.smt``). Every counterexample, whichever method found it, is replayed on the
reference evaluator — it must lie in the domain, satisfy the assumption and break the
guarantee in exact arithmetic — before it is reported; one that fails is not reported
as a violation. A non-finite output (overflow) breaks any guarantee that mentions it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from fractions import Fraction
from typing import Literal

import numpy as np

from icct.ir import Box, Interval, IRError, Policy, domain_box, evaluate, leaf_index

from .errors import PropertyError
from .expressions import (
    ActionIs,
    And,
    Compare,
    Const,
    Formula,
    Or,
    Var,
    holds,
    mentions_action,
    variables,
)
from .properties import Property, PropertySet
from .ranges import output_range, reachable_actions
from .regions import regions
from .smt import find_violation, float_down, float_up

Status = Literal["proved", "violated", "unknown"]
Method = Literal["auto", "box", "smt"]
BOX_METHOD = "leaf boxes (exact)"
SMT_METHOD = "z3 (linear real arithmetic, float rounding bounded)"
_MARGIN = Fraction(1, 10**9)  # relative slack of a second z3 search whose model survives rounding


@dataclass(frozen=True)
class PropertyResult:
    """The verdict on one property, with a replayed counterexample when violated."""

    name: str
    status: Status
    method: str
    seconds: float
    counterexample: tuple[float, ...] | None = None
    leaf: int | None = None
    outputs: tuple[float, ...] | None = None  # deployed outputs at the counterexample
    action: str | None = None  # deployed action at the counterexample (discrete)
    reason: str | None = None  # why unknown, or a note (e.g. a vacuous proof)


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


def _assumption_box(policy: Policy, region: Box, assume: Formula) -> Box | None:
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
            bound = Interval(f, f, True, True) if Fraction(f) == v else Interval(1.0, 0.0,
                                                                                True, True)
        ivs[i] = ivs[i].intersect(bound)
    return Box(tuple(ivs))


def _box_shaped_guarantee(policy: Policy, guarantee: Formula) -> bool:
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
    return {"<=": v <= bound, "<": v < bound, ">=": v >= bound, ">": v > bound,
            "==": v == bound}[op]


def _box_decide(policy: Policy, box: Box,
                guarantee: Formula) -> tuple[Status, tuple[float, ...] | None]:
    """Exact verdict from the leaves of ``box``; the counterexample when violated."""
    items = _conjuncts(guarantee)
    if policy.is_discrete:
        return _box_decide_discrete(policy, box, items)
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


def _box_decide_discrete(policy: Policy, box: Box,
                         items: list[Formula]) -> tuple[Status, tuple[float, ...] | None]:
    actions = reachable_actions(policy, box)
    for c in items:
        if isinstance(c, ActionIs | Or):
            allowed = ({c.action} if c.positive else None) if isinstance(c, ActionIs) else \
                {a.action for a in c.args if isinstance(a, ActionIs)}
            for seen in actions:
                k = policy.actions.index(seen.action)  # type: ignore[union-attr]
                bad = (k not in allowed) if allowed is not None else k == c.action  # type: ignore[union-attr]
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


def _replay(policy: Policy, region: Box, prop: Property,
            x: tuple[float, ...]) -> PropertyResult | None:
    """The counterexample's details when it really breaks ``prop`` in the region, else None."""
    X = np.array(x, dtype=np.float64)
    if not np.isfinite(X).all() or not region.contains(X):
        return None
    env: dict[Var, Fraction] = {("x", i): Fraction(v) for i, v in enumerate(x)}
    if not holds(prop.assume, env):
        return None
    leaf = int(leaf_index(policy, X))
    used = variables(prop.guarantee)
    if policy.is_discrete:
        probs = evaluate(policy, X, raw=True)
        env.update({("p", k): Fraction(float(p)) for k, p in enumerate(probs)})
        action = int(evaluate(policy, X))
        if holds(prop.guarantee, env, action):
            return None
        return PropertyResult(prop.name, "violated", "", 0.0, x, leaf,
                              action=policy.actions[action])  # type: ignore[index]
    y = evaluate(policy, X)
    nonfinite = any(v[0] == "y" and not math.isfinite(y[v[1]]) for v in used)
    if not nonfinite:
        env.update({("y", j): Fraction(float(v)) for j, v in enumerate(y)
                    if math.isfinite(v)})
        if holds(prop.guarantee, env):
            return None
    return PropertyResult(prop.name, "violated", "", 0.0, x, leaf,
                          outputs=tuple(float(v) for v in y))


def _decide(policy: Policy, region: Box, prop: Property, method: Method) -> PropertyResult:
    if any(kind != "x" for kind, _ in variables(prop.assume)) or mentions_action(prop.assume):
        raise PropertyError(f"property {prop.name!r}: the assumption may only mention inputs")
    box = _assumption_box(policy, region, prop.assume)
    box_ok = box is not None and _box_shaped_guarantee(policy, prop.guarantee)
    if method == "box" and not box_ok:
        raise PropertyError(f"property {prop.name!r} is not box-shaped (a box assumption and "
                            "single-output bounds); use method 'auto' or 'smt'")
    if box_ok and method != "smt":
        assert box is not None
        if box.is_empty():
            return PropertyResult(prop.name, "proved", BOX_METHOD, 0.0,
                                  reason="vacuous: no input of the domain meets the assumption")
        status, x = _box_decide(policy, box, prop.guarantee)
        if status == "proved":
            return PropertyResult(prop.name, "proved", BOX_METHOD, 0.0)
        assert x is not None
        replayed = _replay(policy, region, prop, x)
        if replayed is None:
            raise RuntimeError(f"property {prop.name!r}: a leaf-box counterexample failed its "
                               "replay (please report)")
        return _with(replayed, BOX_METHOD)
    verdict, x, reason = find_violation(policy, region, prop.assume, prop.guarantee,
                                        prop.timeout)
    if verdict == "unsat":
        # Say so when the proof holds only because no input meets the assumption.
        inhabited, _, _ = find_violation(policy, region, prop.assume, Const(False),
                                         prop.timeout)
        note = "vacuous: no input of the domain meets the assumption" \
            if inhabited == "unsat" else None
        return PropertyResult(prop.name, "proved", SMT_METHOD, 0.0, reason=note)
    if verdict == "unknown":
        return PropertyResult(prop.name, "unknown", SMT_METHOD, 0.0, reason=reason)
    assert x is not None
    replayed = _replay(policy, region, prop, tuple(x))
    if replayed is not None:
        return _with(replayed, SMT_METHOD)
    # The model sits on a boundary that rounding to doubles crossed: ask for a violation
    # with slack in every inequality, which survives the rounding.
    scale = 1 + max((abs(float(v)) for iv in region for v in iv.float_bounds()
                     if math.isfinite(v)), default=0.0)
    verdict, x, reason = find_violation(policy, region, prop.assume, prop.guarantee,
                                        prop.timeout, margin=_MARGIN * Fraction(scale))
    if verdict == "sat" and x is not None:
        replayed = _replay(policy, region, prop, tuple(x))
        if replayed is not None:
            return _with(replayed, SMT_METHOD)
    return PropertyResult(prop.name, "unknown", SMT_METHOD, 0.0, reason=(
        "z3 found violations only within float rounding of the assumption or guarantee "
        "boundary; none replayed on the float64 controller" if reason is None else reason))


def _with(result: PropertyResult, method: str) -> PropertyResult:
    return PropertyResult(result.name, result.status, method, 0.0, result.counterexample,
                          result.leaf, result.outputs, result.action, result.reason)


def check(policy: Policy, properties: PropertySet | Iterable[Property], *,
          method: Method = "auto",
          on_result: Callable[[PropertyResult], None] | None = None
          ) -> tuple[PropertyResult, ...]:
    """Decide every property on the declared domain (narrowed by the file's [domain]).

    ``method``: "auto" (leaf boxes where the property's shape allows, else z3), "box"
    (PropertyError for a property that is not box-shaped) or "smt" (z3 for all).
    ``on_result`` is called after each property (for progress reporting).
    """
    if method not in ("auto", "box", "smt"):
        raise PropertyError(f"unknown method {method!r}; use auto, box or smt")
    if isinstance(properties, PropertySet):
        props, domain = properties.properties, properties.domain
    else:
        props, domain = tuple(properties), {}
    try:
        region = domain_box(policy, domain or None)
    except IRError as exc:
        raise PropertyError(f"[domain]: {exc}") from None
    results = []
    for prop in props:
        start = time.perf_counter()
        result = _decide(policy, region, prop, method)
        result = PropertyResult(result.name, result.status, result.method,
                                time.perf_counter() - start, result.counterexample,
                                result.leaf, result.outputs, result.action, result.reason)
        results.append(result)
        if on_result is not None:
            on_result(result)
    return tuple(results)
