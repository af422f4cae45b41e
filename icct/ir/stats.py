"""Size and complexity of a policy."""

from __future__ import annotations

from dataclasses import dataclass

from .model import CategoricalLeaf, ConstantLeaf, LinearLeaf, Policy, Split


@dataclass(frozen=True)
class Stats:
    """Depth (edges on the longest root-to-leaf path), counts, and the inputs read."""

    depth: int
    nodes: int
    leaves: int
    splits: int
    constant_leaves: int
    linear_leaves: int
    categorical_leaves: int
    features_used: tuple[str, ...]
    active_parameters: int


def stats(policy: Policy) -> Stats:
    """Structure of ``policy``.

    ``features_used``: the inputs read by a split or a linear term, in input order.
    ``active_parameters`` counts what the deployed tree uses, as chapter 7.7.1 of the
    dissertation counts a crisp tree: 2 per split (feature, threshold), 1 per constant
    output, 1 + 2 per term for a linear output (bias; feature and coefficient per term),
    and one probability per action for a categorical leaf.
    """
    depth = [0] * len(policy.nodes)
    used: set[int] = set()
    params = 0
    kinds = {ConstantLeaf: 0, LinearLeaf: 0, CategoricalLeaf: 0}
    for i, node in enumerate(policy.nodes):
        if isinstance(node, Split):
            depth[node.true] = depth[node.false] = depth[i] + 1
            used.add(node.feature)
            params += 2
            continue
        kinds[type(node)] += 1
        if isinstance(node, ConstantLeaf):
            params += len(node.values)
        elif isinstance(node, LinearLeaf):
            for out in node.outputs:
                params += 1 + 2 * len(out.terms)
                used.update(t.feature for t in out.terms)
        else:
            params += len(node.probs)
    leaves = sum(kinds.values())
    return Stats(
        depth=max(depth),
        nodes=len(policy.nodes),
        leaves=leaves,
        splits=len(policy.nodes) - leaves,
        constant_leaves=kinds[ConstantLeaf],
        linear_leaves=kinds[LinearLeaf],
        categorical_leaves=kinds[CategoricalLeaf],
        features_used=tuple(policy.inputs[i].name for i in sorted(used)),
        active_parameters=params,
    )
