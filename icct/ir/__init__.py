"""The typed tree IR: model, JSON I/O, validation, the reference evaluator, tree operations.

Imports only the standard library and numpy (scikit-learn only inside ``from_sklearn``).
The names that need numpy (boxes, the evaluator, pruning, the scikit-learn import) are
loaded on first use, so reading a policy and its statistics (``icct info``) never
imports numpy.
"""

from typing import TYPE_CHECKING

from ..lazy import lazy_names
from .errors import IRError
from .jsonio import digest, dump, dumps, from_document, load, loads, to_document
from .model import (
    CategoricalLeaf,
    ConstantLeaf,
    Input,
    LinearLeaf,
    LinearOutput,
    Output,
    Policy,
    Split,
    Term,
    Transform,
)
from .simplify import simplify
from .specialize import specialize
from .stats import Stats, stats

_LAZY = {
    **dict.fromkeys(
        [
            "Box",
            "Interval",
            "declared_domain",
            "domain_box",
            "leaf_boxes",
            "node_boxes",
            "reachable",
        ],
        ".boxes",
    ),
    **dict.fromkeys(
        [
            "apply_transform",
            "evaluate",
            "evaluate_in_leaves",
            "evaluate_row_outputs",
            "evaluate_rows",
            "in_domain",
            "leaf_index",
            "path",
        ],
        ".evaluate",
    ),
    **dict.fromkeys(["LeafTable", "leaf_table"], ".tables"),
    "prune": ".prune",
    "from_sklearn": ".sklearn",
}

if TYPE_CHECKING:  # what the lazy names are, for the type checker
    from .boxes import Box, Interval, declared_domain, domain_box, leaf_boxes, node_boxes, reachable
    from .evaluate import (
        apply_transform,
        evaluate,
        evaluate_in_leaves,
        evaluate_row_outputs,
        evaluate_rows,
        in_domain,
        leaf_index,
        path,
    )
    from .prune import prune
    from .sklearn import from_sklearn
    from .tables import LeafTable, leaf_table

lazy_names(__name__, _LAZY)

__all__ = [
    "Box",
    "CategoricalLeaf",
    "ConstantLeaf",
    "IRError",
    "Input",
    "Interval",
    "LeafTable",
    "LinearLeaf",
    "LinearOutput",
    "Output",
    "Policy",
    "Split",
    "Stats",
    "Term",
    "Transform",
    "apply_transform",
    "declared_domain",
    "digest",
    "domain_box",
    "dump",
    "dumps",
    "evaluate",
    "evaluate_in_leaves",
    "evaluate_row_outputs",
    "evaluate_rows",
    "from_document",
    "from_sklearn",
    "in_domain",
    "leaf_boxes",
    "leaf_index",
    "leaf_table",
    "load",
    "loads",
    "node_boxes",
    "path",
    "prune",
    "reachable",
    "simplify",
    "specialize",
    "stats",
    "to_document",
]
