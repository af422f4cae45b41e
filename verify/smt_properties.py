"""Deciding any property with z3 (``method="smt"``, and what ``auto`` cannot do by LP).

``verify.smt`` encodes the tree and the property over linear real arithmetic with each leaf's
float rounding bounded, so "unsat" is a proof for the float64 controller. A model is a
candidate: rounded to doubles and replayed on the reference evaluator. A model that sits on
a boundary that the rounding crossed is searched again with slack in every inequality, the
slack relative to the numbers that matter (the first model's inputs, the property's
constants and the policy's thresholds), so that it survives rounding; if none replays, the
answer is "unknown" with the reason.
"""

from __future__ import annotations

from dataclasses import replace
from fractions import Fraction

from icct.ir import Box, Policy, Split

from .expressions import And, Compare, Const, Formula, Not, Or
from .properties import Property
from .smt import find_violation
from .verdicts import PropertyResult, replay_violation

METHOD = "z3 (linear real arithmetic, float rounding bounded)"
MARGIN = Fraction(1, 10**9)  # relative slack of the second search


def decide_smt(policy: Policy, region: Box, prop: Property) -> PropertyResult:
    verdict, x, reason = find_violation(policy, region, prop.assume, prop.guarantee, prop.timeout)
    if verdict == "unsat":
        inhabited, _, _ = find_violation(policy, region, prop.assume, Const(False), prop.timeout)
        vacuous = inhabited == "unsat"
        return PropertyResult(
            prop.name,
            "proved",
            METHOD,
            0.0,
            vacuous=vacuous,
            reason=("vacuous: no input of the domain meets the assumption" if vacuous else None),
        )
    if verdict == "unknown":
        return PropertyResult(prop.name, "unknown", METHOD, 0.0, reason=reason)
    assert x is not None
    replayed = replay_violation(policy, region, prop, tuple(x))
    if replayed is not None:
        return _as_smt(replayed)
    scale = 1 + max(
        [abs(v) for v in x]
        + _constants(prop.assume)
        + _constants(prop.guarantee)
        + [abs(float(n.threshold)) for n in policy.nodes if isinstance(n, Split)]
    )
    verdict, x, reason = find_violation(
        policy, region, prop.assume, prop.guarantee, prop.timeout, margin=MARGIN * Fraction(scale)
    )
    if verdict == "sat" and x is not None:
        replayed = replay_violation(policy, region, prop, tuple(x))
        if replayed is not None:
            return _as_smt(replayed)
    return PropertyResult(
        prop.name,
        "unknown",
        METHOD,
        0.0,
        reason=(
            "z3 found violations only within float rounding of the assumption or guarantee "
            "boundary; none replayed on the float64 controller"
            if reason is None
            else reason
        ),
    )


def _constants(f: Formula) -> list[float]:
    if isinstance(f, Compare):
        return [abs(float(f.lin.const))]
    if isinstance(f, Not):
        return _constants(f.arg)
    if isinstance(f, And | Or):
        return [c for a in f.args for c in _constants(a)]
    return []


def _as_smt(result: PropertyResult) -> PropertyResult:
    return replace(result, method=METHOD)
