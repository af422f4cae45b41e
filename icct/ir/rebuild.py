"""Rebuild a tree top-down, skipping decided splits: the shared core of prune, specialize
and simplify. Iterative (no recursion limit on deep trees); output in preorder, so every
child index is greater than its parent's."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from .model import Node, Split

Follow = Callable[[int, Split], int | None]
MapLeaf = Callable[[int, Node], Node]


def rebuild(
    nodes: Sequence[Node],
    follow: Follow,
    map_leaf: MapLeaf,
    map_feature: Callable[[int], int] = lambda f: f,
) -> list[Node]:
    """New node list of the tree reachable from the root.

    ``follow(i, split)`` returns the child to go to when split ``i`` is decided (the split
    disappears) or None to keep it; ``map_leaf(i, leaf)`` gives the new leaf;
    ``map_feature`` renumbers split features.
    """
    out: list[Node | None] = []
    kept: dict[int, Split] = {}
    children: dict[int, list[int]] = {}
    stack: list[tuple[int, int, int]] = [(0, -1, 0)]
    while stack:
        old, parent, side = stack.pop()
        node = nodes[old]
        while isinstance(node, Split):
            nxt = follow(old, node)
            if nxt is None:
                break
            old, node = nxt, nodes[nxt]
        k = len(out)
        if parent >= 0:
            children[parent][side] = k
        if isinstance(node, Split):
            out.append(None)
            kept[k] = node
            children[k] = [-1, -1]
            stack.append((node.false, k, 1))
            stack.append((node.true, k, 0))
        else:
            out.append(map_leaf(old, node))
    for k, split in kept.items():
        true, false = children[k]
        out[k] = Split(map_feature(split.feature), split.op, split.threshold, true, false)
    return out  # type: ignore[return-value]  # the loop above filled every None
