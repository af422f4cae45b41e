"""Deciding properties: the method for each, one budget, and every verdict replayed.

Methods, each exact for the float64 controller:
- ``box`` (``verify.box_properties``): a box assumption and single-output bounds, decided by
  exact output ranges over leaf boxes — no solver;
- ``lp`` (``verify.lp_properties``): any property whose assumption and guarantee are linear
  over inputs, identity/clip outputs and probabilities (a tanh_affine output compared alone
  with a constant), decided leaf by leaf with LPs and rigorous dual bounds;
- ``smt`` (``verify.smt_properties``): z3 over linear real arithmetic, for everything else
  (a tanh_affine output inside a larger expression is unknown, never guessed).
``auto`` takes the first that applies: box, then LP, then z3. Every counterexample, whichever
method found it, is replayed on the reference evaluator (``verdicts.replay_violation``) —
it must lie in the domain, satisfy the assumption and break the guarantee in exact
arithmetic — before it is reported. The shape of every property is checked against the
method before any property is decided, so a bad request fails before it prints anything.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import replace
from typing import Literal

from icct.ir import Box, IRError, Policy, domain_box

from . import box_properties, lp_properties
from .errors import PropertyError
from .expressions import And, mentions_action, nnf, variables
from .properties import Property, PropertySet
from .smt import Unsupported
from .smt_properties import METHOD as SMT_METHOD
from .smt_properties import decide_smt
from .verdicts import PropertyResult, Status, replay_violation

Method = Literal["auto", "box", "lp", "smt"]
METHODS: tuple[str, ...] = ("auto", "box", "lp", "smt")
BOX_METHOD = box_properties.METHOD
LP_METHOD = lp_properties.METHOD
VACUOUS = "vacuous: no input of the domain meets the assumption"

__all__ = [
    "BOX_METHOD",
    "LP_METHOD",
    "METHODS",
    "SMT_METHOD",
    "Method",
    "PropertyResult",
    "Status",
    "check",
]


def _plan(policy: Policy, region: Box, prop: Property, method: Method) -> str:
    """The method that decides ``prop``: box, lp or smt. PropertyError when the property
    does not fit the method asked for."""
    if any(kind != "x" for kind, _ in variables(prop.assume)) or mentions_action(prop.assume):
        raise PropertyError(f"property {prop.name!r}: the assumption may only mention inputs")
    box = box_properties.assumption_box(policy, region, prop.assume)
    box_ok = box is not None and box_properties.box_shaped_guarantee(policy, prop.guarantee)
    if method == "box" and not box_ok:
        raise PropertyError(
            f"property {prop.name!r} is not box-shaped (a box assumption and "
            "single-output bounds); use method 'auto', 'lp' or 'smt'"
        )
    if box_ok and method in ("auto", "box"):
        return "box"
    if method == "smt":
        return "smt"
    try:
        lp_properties.cases(policy, And((nnf(prop.assume), nnf(prop.guarantee, True))))
    except Unsupported as exc:
        if method == "lp":
            raise PropertyError(
                f"property {prop.name!r} is not linear ({exc}); use method 'auto' or 'smt'"
            ) from None
        return "smt"
    return "lp"


def _decide_box(policy: Policy, region: Box, prop: Property) -> PropertyResult:
    box = box_properties.assumption_box(policy, region, prop.assume)
    assert box is not None
    if box.is_empty():
        return PropertyResult(prop.name, "proved", BOX_METHOD, 0.0, reason=VACUOUS, vacuous=True)
    status, x = box_properties.decide_box(policy, box, prop.guarantee)
    if status == "proved":
        return PropertyResult(prop.name, "proved", BOX_METHOD, 0.0)
    assert x is not None
    replayed = replay_violation(policy, region, prop, x)
    if replayed is None:
        raise RuntimeError(
            f"property {prop.name!r}: a leaf-box counterexample failed its replay (please report)"
        )
    return replace(replayed, method=BOX_METHOD)


def _decide_lp(policy: Policy, region: Box, prop: Property, fallback: bool) -> PropertyResult:
    try:
        found = lp_properties.find_violation(policy, region, prop)
        if found.witness is not None:
            replayed = replay_violation(policy, region, prop, found.witness)
            assert replayed is not None  # find_violation reports replayed witnesses only
            return replace(replayed, method=LP_METHOD)
        if found.open_leaves:
            return PropertyResult(
                prop.name,
                "unknown",
                LP_METHOD,
                0.0,
                reason=(
                    "violations exist only within float rounding of a boundary (leaves "
                    + ", ".join(map(str, found.open_leaves[:5]))
                    + (", ..." if len(found.open_leaves) > 5 else "")
                    + "), and no double input there replays as one"
                ),
            )
        vacuous = lp_properties.assumption_empty(policy, region, prop)
    except Unsupported as exc:
        if fallback:
            result = decide_smt(policy, region, prop)
            return replace(result, method=f"{result.method} (LP not applicable: {exc})")
        return PropertyResult(prop.name, "unknown", LP_METHOD, 0.0, reason=str(exc))
    return PropertyResult(
        prop.name, "proved", LP_METHOD, 0.0, vacuous=vacuous, reason=VACUOUS if vacuous else None
    )


def check(
    policy: Policy,
    properties: PropertySet | Iterable[Property],
    *,
    method: Method = "auto",
    on_result: Callable[[PropertyResult], None] | None = None,
) -> tuple[PropertyResult, ...]:
    """Decide every property on the declared domain (narrowed by the file's [domain]).

    ``method``: "auto" (leaf boxes where the property's shape allows, else LP where it is
    linear, else z3), "box", "lp" (PropertyError for a property that does not fit, raised
    before any property is decided) or "smt" (z3 for all). ``on_result`` is called after each
    property (for progress reporting).
    """
    if method not in METHODS:
        raise PropertyError(f"unknown method {method!r}; use {', '.join(METHODS)}")
    if isinstance(properties, PropertySet):
        props, domain = properties.properties, properties.domain
    else:
        props, domain = tuple(properties), {}
    try:
        region = domain_box(policy, domain or None)
    except IRError as exc:
        raise PropertyError(f"[domain]: {exc}") from None
    plans = [(prop, _plan(policy, region, prop, method)) for prop in props]
    results = []
    for prop, how in plans:
        start = time.perf_counter()
        if how == "box":
            result = _decide_box(policy, region, prop)
        elif how == "lp":
            result = _decide_lp(policy, region, prop, fallback=method == "auto")
        else:
            result = decide_smt(policy, region, prop)
        result = replace(result, seconds=time.perf_counter() - start)
        results.append(result)
        if on_result is not None:
            on_result(result)
    return tuple(results)
