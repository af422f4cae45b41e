"""Merge splits whose two subtrees compute the same thing."""

from __future__ import annotations

import math

from .model import CategoricalLeaf, ConstantLeaf, LinearLeaf, Node, Policy, Split
from .rebuild import rebuild

Key = tuple[object, ...]


def _bits(x: float) -> str:
    """Exact identity of a float (keeps -0.0 apart from 0.0)."""
    return float(x).hex()


def _as_constant(leaf: Node) -> Node:
    """A linear leaf without terms is the constant leaf of its biases."""
    if isinstance(leaf, LinearLeaf) and all(not o.terms for o in leaf.outputs):
        return ConstantLeaf(tuple(o.bias for o in leaf.outputs))
    return leaf


def _leaf_key(leaf: Node) -> Key:
    if isinstance(leaf, ConstantLeaf):
        return ("c", *map(_bits, leaf.values))
    if isinstance(leaf, LinearLeaf):
        return (
            "l",
            *(
                (_bits(o.bias), *((t.feature, _bits(t.coef)) for t in o.terms))
                for o in leaf.outputs
            ),
        )
    assert isinstance(leaf, CategoricalLeaf)  # the third leaf kind
    return ("p", *map(_bits, leaf.probs))


def simplify(policy: Policy) -> Policy:
    """Same function, with every split whose subtrees are identical replaced by one of them.

    Subtrees are compared bottom-up after simplification of their own subtrees, so chains
    of redundant splits collapse in one call. Linear leaves with no terms become constant
    leaves (same values). Equality is exact: leaf numbers are compared bit for bit.
    """
    nodes = [_as_constant(n) for n in policy.nodes]
    ids: dict[Key, int] = {}
    key_id = [0] * len(nodes)
    for i in range(len(nodes) - 1, -1, -1):
        node = nodes[i]
        if isinstance(node, Split):
            t, f = key_id[node.true], key_id[node.false]
            if t == f:
                key_id[i] = t
                continue
            # x < t is x <= nextafter(t, -inf) for every float64; + 0.0 maps -0.0 to 0.0
            # (x <= -0.0 and x <= 0.0 are the same comparison).
            t_le = node.threshold if node.op == "<=" else math.nextafter(node.threshold, -math.inf)
            key: Key = ("s", node.feature, _bits(t_le + 0.0), t, f)
        else:
            key = _leaf_key(node)
        key_id[i] = ids.setdefault(key, len(ids))

    def follow(_: int, split: Split) -> int | None:
        return split.true if key_id[split.true] == key_id[split.false] else None

    def keep(_: int, leaf: Node) -> Node:
        return leaf

    return policy.replace(nodes=rebuild(nodes, follow, keep))
