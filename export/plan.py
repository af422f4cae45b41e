"""What both code generators need to know about a tree: its mode, its leaves, its actions."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from icct.ir import CategoricalLeaf, ConstantLeaf, LinearLeaf, Policy, Split, apply_transform, stats

from .errors import ExportError

MODES = ("auto", "nested", "table")
AUTO_DEPTH = 32  # auto: nested if/else up to this depth, table-driven beyond it


def choose_mode(policy: Policy, mode: str, nested_limit: int, lang: str) -> str:
    """``"nested"`` or ``"table"``. Auto picks nested up to depth ``AUTO_DEPTH``; nested is
    refused beyond ``nested_limit`` levels (what ``lang`` compilers reliably accept)."""
    if mode not in MODES:
        raise ExportError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    depth = stats(policy).depth
    if mode == "auto":
        return "nested" if depth <= AUTO_DEPTH else "table"
    if mode == "nested" and depth > nested_limit:
        raise ExportError(f"the tree is {depth} levels deep; nested {lang} code is limited "
                          f"to {nested_limit} levels: use mode 'table' (or 'auto')")
    return mode


def argmax(probs: tuple[float, ...]) -> int:
    """The deployed action of a categorical leaf: the highest probability, lowest index
    on ties."""
    best = 0
    for k, p in enumerate(probs):
        if p > probs[best]:
            best = k
    return best


def leaf_terms(policy: Policy, node: ConstantLeaf | LinearLeaf,
               ) -> Iterator[tuple[float, tuple[tuple[int, float], ...]]]:
    """Per output: (bias, ((feature, coef), ...)) in the stored order; a constant leaf is a
    bias without terms."""
    if isinstance(node, ConstantLeaf):
        for v in node.values:
            yield v, ()
    else:
        for out in node.outputs:
            yield out.bias, tuple((t.feature, t.coef) for t in out.terms)


def deployed(policy: Policy, j: int, value: float) -> float:
    """Output ``j`` deployed from a leaf value that does not depend on the input, computed
    by the reference evaluator.

    Generated code stores this instead of transforming a constant at run time: a compiler
    may fold ``tanh(constant)`` at compile time, correctly rounded, where the reference
    calls the C library's ``tanh``, which can differ by an ulp.
    """
    return float(apply_transform(policy.outputs[j].transform, np.array([value]))[0])


def node_note(policy: Policy, i: int) -> str:
    """Plain description of node ``i`` for a comment (names as in the IR, repr numbers)."""
    node = policy.nodes[i]
    if isinstance(node, Split):
        return (f"node {i}: {policy.inputs[node.feature].name} {node.op} "
                f"{node.threshold!r}")
    if isinstance(node, CategoricalLeaf):
        assert policy.actions is not None
        return f"leaf {i}: action {policy.actions[argmax(node.probs)]}"
    parts = []
    for out, (bias, terms) in zip(policy.outputs, leaf_terms(policy, node), strict=True):
        expr = " + ".join([repr(bias)] + [f"{c!r}*{policy.inputs[f].name}" for f, c in terms])
        parts.append(f"{out.name} = {expr}")
    return f"leaf {i}: " + "; ".join(parts)


def preorder(policy: Policy) -> Iterator[tuple[str, int, int]]:
    """Events of a nested rendering without recursion: ("split", node, level) opens a
    split's true branch, ("else", node, level) its false branch, ("end", node, level) closes
    it, ("leaf", node, level) is a leaf."""
    stack: list[tuple[str, int, int]] = [("node", 0, 0)]
    while stack:
        kind, i, level = stack.pop()
        node = policy.nodes[i]
        if kind != "node":
            yield kind, i, level
        elif isinstance(node, Split):
            yield "split", i, level
            stack += [("end", i, level), ("node", node.false, level + 1),
                      ("else", i, level), ("node", node.true, level + 1)]
        else:
            yield "leaf", i, level
