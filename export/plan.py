"""What both code generators need to know about a tree: its mode, its leaves, its actions."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from icct.ir import (
    CategoricalLeaf,
    Policy,
    Split,
    apply_transform,
    leaf_table,
    stats,
)

from .errors import ExportError

MODES = ("auto", "nested", "table")


def choose_mode(policy: Policy, mode: str, auto_nodes: int) -> str:
    """``"nested"`` or ``"table"``. Nested code nests only the smaller side of each split
    (see ``flat_preorder``), so any tree can be written nested whatever its depth; auto
    picks nested up to ``auto_nodes`` nodes, where compilers still take the code in
    seconds, and static tables and a loop beyond."""
    if mode not in MODES:
        raise ExportError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    if mode == "auto":
        return "nested" if len(policy.nodes) <= auto_nodes else "table"
    return mode


def subtree_sizes(policy: Policy) -> list[int]:
    """Number of nodes under (and including) each node."""
    size = [1] * len(policy.nodes)
    for i in range(len(policy.nodes) - 1, -1, -1):  # children have larger ids
        node = policy.nodes[i]
        if isinstance(node, Split):
            size[i] += size[node.true] + size[node.false]
    return size


def flat_preorder(policy: Policy) -> Iterator[tuple[str, int, int, bool]]:
    """Events of nested code with early returns, without recursion: ``("if", node, level,
    side)`` opens a block for the split's ``side`` child (True: the true child, else the
    false one), the smaller of the two; ``("end", node, level, side)`` closes it, and the
    other child follows at the same level; ``("leaf", node, level, False)`` is a leaf,
    whose code ends the function. A block holds at most half of what encloses it, so the
    code nests at most log2(nodes) levels deep: a chain of any length is flat."""
    size = subtree_sizes(policy)
    stack: list[tuple[str, int, int, bool]] = [("node", 0, 0, False)]
    while stack:
        kind, i, level, side = stack.pop()
        node = policy.nodes[i]
        if kind == "end":
            yield kind, i, level, side
        elif isinstance(node, Split):
            side = size[node.true] <= size[node.false]
            inner, outer = (node.true, node.false) if side else (node.false, node.true)
            yield "if", i, level, side
            stack += [
                ("node", outer, level, False),
                ("end", i, level, side),
                ("node", inner, level + 1, False),
            ]
        else:
            yield "leaf", i, level, False


def nesting(policy: Policy) -> int:
    """The deepest block ``flat_preorder`` opens (0: a single leaf)."""
    return max(
        (level + 1 for kind, _, level, _ in flat_preorder(policy) if kind == "if"), default=0
    )


def features_read(policy: Policy) -> list[int]:
    """The inputs a split or a linear term reads, in input order: only these can change
    the result, so only these need a domain check."""
    return [policy.input_index(name) for name in stats(policy).features_used]


def argmax(probs: tuple[float, ...]) -> int:
    """The deployed action of a categorical leaf: the highest probability, lowest index
    on ties."""
    best = 0
    for k, p in enumerate(probs):
        if p > probs[best]:
            best = k
    return best


def leaf_terms(policy: Policy, i: int) -> list[tuple[float, tuple[tuple[int, float], ...]]]:
    """Per output of leaf ``i``: (bias, ((feature, coef), ...)) in the stored order, from
    the IR's leaf table; a constant leaf is a bias without terms."""
    table = leaf_table(policy)
    r = table.row[i]
    return [
        (float(b), terms) for b, terms in zip(table.bias[r].tolist(), table.terms[r], strict=True)
    ]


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
        return f"node {i}: {policy.inputs[node.feature].name} {node.op} {node.threshold!r}"
    if isinstance(node, CategoricalLeaf):
        assert policy.actions is not None
        return f"leaf {i}: action {policy.actions[argmax(node.probs)]}"
    parts = []
    for out, (bias, terms) in zip(policy.outputs, leaf_terms(policy, i), strict=True):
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
            stack += [
                ("end", i, level),
                ("node", node.false, level + 1),
                ("else", i, level),
                ("node", node.true, level + 1),
            ]
        else:
            yield "leaf", i, level
