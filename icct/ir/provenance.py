"""The description of a derived policy: what was done to it, then what it was.

A learned or hand-written policy's description often states its shape ("A 4-leaf ICCT
..."); once pruned or specialized that is no longer true of the result. The derived policy's
description says what was done and how its size changed, and keeps the inherited text after
``From:`` as the description of what it came from.
"""

from __future__ import annotations

from .model import Policy


def _leaves(n: int) -> str:
    return f"{n} leaf" if n == 1 else f"{n} leaves"


def derived_description(before: Policy, after: Policy, what: str) -> str | None:
    """``"<what> (<n> leaves -> <m> leaves). From: <before's description>"``, or before's
    description unchanged when ``after`` has the same nodes and inputs (nothing was done)."""
    if after.nodes == before.nodes and after.inputs == before.inputs:
        return before.description
    n, m = len(before.leaf_ids()), len(after.leaf_ids())
    text = f"{what} ({_leaves(n)} -> {_leaves(m)})."
    return f"{text} From: {before.description}" if before.description else text
