"""What an edit changed in a tree: the two trees compared node by node from the root.

Node ids move when a subtree is replaced by a leaf, so nodes are matched by their path
from the root (the yes/no answers leading to them), not by id. Each difference is one
change: a split's input, operator or threshold; a leaf's law; a subtree replaced by a leaf
or a leaf grown into a subtree; or a change of the policy's header (inputs, outputs,
actions, name, description). A leaf is *touched* when its law changed, when it replaced a
subtree, or when a split above it changed (its region moved).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from icct.ir import Policy, Split, to_document

_HEADER = ("name", "description", "inputs", "outputs", "actions")


@dataclass(frozen=True)
class Change:
    """One difference; ``node`` is the id in the new tree (None for header changes)."""

    kind: str  # "split", "leaf", "pruned", "grown", "header"
    node: int | None
    path: str
    text: str
    before: Any = None
    after: Any = None

    def to_json(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "node": self.node,
            "path": self.path,
            "text": self.text,
            "before": self.before,
            "after": self.after,
        }


@dataclass
class Diff:
    """The changes from one policy to another and the new tree's touched leaves."""

    changes: list[Change] = field(default_factory=list)
    touched: set[int] = field(default_factory=set)

    def to_json(self) -> dict[str, Any]:
        return {
            "changes": [c.to_json() for c in self.changes],
            "leaves_touched": sorted(self.touched),
        }


def _split_text(policy: Policy, node: Split) -> str:
    return f"{policy.inputs[node.feature].name} {node.op} {node.threshold!r}"


def _leaves_under(policy: Policy, i: int) -> list[int]:
    out, stack = [], [i]
    while stack:
        k = stack.pop()
        node = policy.nodes[k]
        if isinstance(node, Split):
            stack += [node.false, node.true]
        else:
            out.append(k)
    return sorted(out)


def diff(old: Policy, new: Policy) -> Diff:
    """The changes that turn ``old`` into ``new``, in preorder of the new tree."""
    result = Diff()
    old_doc, new_doc = to_document(old), to_document(new)
    old_nodes, new_nodes = old_doc["nodes"], new_doc["nodes"]
    for key in _HEADER:
        if old_doc.get(key) != new_doc.get(key):
            result.changes.append(
                Change(
                    "header",
                    None,
                    "",
                    f"the policy's {key} changed",
                    old_doc.get(key),
                    new_doc.get(key),
                )
            )
    stack: list[tuple[int, int, str, bool]] = [(0, 0, "root", False)]
    while stack:
        a, b, where, moved = stack.pop()
        na, nb = old.nodes[a], new.nodes[b]
        if isinstance(na, Split) and isinstance(nb, Split):
            changed = (na.feature, na.op, na.threshold) != (nb.feature, nb.op, nb.threshold)
            if changed:
                result.changes.append(
                    Change(
                        "split",
                        b,
                        where,
                        f"node {b}: {_split_text(old, na)} → {_split_text(new, nb)}",
                        old_nodes[a]["split"],
                        new_nodes[b]["split"],
                    )
                )
            stack.append((na.false, nb.false, f"{where}/no", moved or changed))
            stack.append((na.true, nb.true, f"{where}/yes", moved or changed))
        elif isinstance(na, Split):
            gone = _leaves_under(old, a)
            result.changes.append(
                Change(
                    "pruned",
                    b,
                    where,
                    f"node {b}: the subtree with leaves "
                    f"{', '.join(map(str, gone))} (old ids) replaced by a leaf",
                    {"leaves": gone},
                    new_nodes[b]["leaf"],
                )
            )
            result.touched.add(b)
        elif isinstance(nb, Split):
            result.changes.append(
                Change(
                    "grown",
                    b,
                    where,
                    f"node {b}: a leaf replaced by a subtree",
                    old_nodes[a]["leaf"],
                    new_nodes[b]["split"],
                )
            )
            result.touched.update(_leaves_under(new, b))
        else:
            before, after = old_nodes[a]["leaf"], new_nodes[b]["leaf"]
            if before != after:
                result.changes.append(
                    Change("leaf", b, where, f"leaf {b}: its law changed", before, after)
                )
                result.touched.add(b)
            elif moved:
                result.touched.add(b)
    return result
