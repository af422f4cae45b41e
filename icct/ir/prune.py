"""Contextual pruning (dissertation chapter 9.4) with exact open/closed box ends."""

from __future__ import annotations

import math
from dataclasses import replace

from .boxes import Bounds, Box, domain_box, reachable
from .model import Node, Policy, Split
from .rebuild import rebuild


def prune(policy: Policy, domain: Box | Bounds | None = None) -> Policy:
    """The same function on the domain, without what no domain input can reach.

    Splits whose outcome is decided by their ancestors and the declared (or given)
    domain vanish, and so do the branches they never take. A given ``domain`` (name ->
    (low, high), closed, None for unbounded) is intersected with the declared one, and the
    result declares that narrower domain (open ends as the nearest float64 inside), since
    outside it the two policies may differ.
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
        return policy.replace(nodes=nodes)
    inputs = []
    for inp, iv in zip(policy.inputs, box, strict=True):
        low, high = iv.float_bounds()
        inputs.append(replace(inp, low=low if math.isfinite(iv.low) else None,
                              high=high if math.isfinite(iv.high) else None))
    return policy.replace(nodes=nodes, inputs=inputs)
