"""Contextual pruning (dissertation chapter 9.4) with exact open/closed box ends."""

from __future__ import annotations

import math
from dataclasses import replace

from ..display import name_text, number
from .boxes import Bounds, Box, domain_box, reachable
from .model import Node, Policy, Split
from .provenance import derived_description
from .rebuild import rebuild


def prune(policy: Policy, domain: Box | Bounds | None = None) -> Policy:
    """The same function on the domain, without what no domain input can reach.

    Splits whose outcome is decided by their ancestors and the declared (or given)
    domain vanish, and so do the branches they never take. A given ``domain`` (name ->
    (low, high), closed, None for unbounded) is intersected with the declared one, and the
    result declares that narrower domain (open ends as the nearest float64 inside), since
    outside it the two policies may differ. The description says what was pruned
    (``icct.ir.provenance``).
    """
    box = domain_box(policy, domain)
    reached = reachable(policy, box)

    def follow(i: int, split: Split) -> int | None:
        true_ok, false_ok = split.true in reached, split.false in reached
        if true_ok and false_ok:
            return None
        return split.true if true_ok else split.false

    def keep(_: int, leaf: Node) -> Node:
        return leaf

    nodes = rebuild(policy.nodes, follow, keep)
    if domain is None:
        result = policy.replace(nodes=nodes)
        return result.replace(
            description=derived_description(policy, result, "Pruned to its declared domain")
        )
    inputs = []
    narrowed = []
    for inp, iv in zip(policy.inputs, box, strict=True):
        low, high = iv.float_bounds()
        new = replace(
            inp,
            low=low if math.isfinite(iv.low) else None,
            high=high if math.isfinite(iv.high) else None,
        )
        if (new.low, new.high) != (inp.low, inp.high):
            narrowed.append(
                f"{name_text(inp.name)} in [{_end(new.low, '-inf')}, {_end(new.high, 'inf')}]"
            )
        inputs.append(new)
    result = policy.replace(nodes=nodes, inputs=inputs)
    what = f"Pruned to {', '.join(narrowed)}" if narrowed else "Pruned to its declared domain"
    return result.replace(description=derived_description(policy, result, what))


def _end(x: float | None, unbounded: str) -> str:
    return unbounded if x is None else number(x)
