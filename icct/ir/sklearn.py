"""Import scikit-learn decision trees into the IR, deciding exactly as ``predict`` does.

scikit-learn casts inputs to float32 and then tests ``float32(x) <= threshold`` (the float32
promoted to float64). The IR compares the float64 input directly, so each threshold is
replaced by the point where float32 rounding changes sides: with ``f`` the largest float32
``<= threshold`` and ``g`` the next float32 above it, ``float32(x) <= threshold`` holds
exactly when ``x`` rounds to ``f`` or below, i.e. ``x < (f+g)/2``, or ``x <= (f+g)/2`` when
``f`` has an even significand (round-half-to-even sends the midpoint to ``f``). The midpoint
is exact in float64. NaN differs: scikit-learn may send it either way per node
(``missing_go_to_left``), the IR always sends it to the false child. A split scikit-learn
stores with threshold +inf (it separates missing values only) becomes ``x <= DBL_MAX``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .boxes import Bounds
from .errors import IRError
from .model import CategoricalLeaf, ConstantLeaf, Input, Node, Op, Output, Policy, Split
from .validate import PROB_SUM_TOLERANCE

_F32_OVERFLOW = 2.0**128  # the first power of two past float32's largest finite value


def _f32_threshold(threshold: float) -> tuple[Op, float]:
    """(op, t) with ``x op t`` == ``float32(x) <= threshold`` for every float64 x."""
    t = float(threshold)
    if t == np.inf:
        # A split that only separates missing values: every number goes left. The largest
        # double agrees on every input scikit-learn accepts (it rejects infinities).
        return "<=", float(np.finfo(np.float64).max)
    if not np.isfinite(t):
        raise IRError(f"threshold {t!r} is not finite")
    with np.errstate(over="ignore"):  # float32 overflow to ±inf is intended here
        f = np.float32(t) if abs(t) < _F32_OVERFLOW else np.float32(np.copysign(np.inf, t))
        if float(f) > t:
            f = np.nextafter(f, np.float32(-np.inf))
        g = np.nextafter(f, np.float32(np.inf))
    lo = -_F32_OVERFLOW if np.isneginf(f) else float(f)
    hi = _F32_OVERFLOW if np.isposinf(g) else float(g)
    midpoint = (lo + hi) / 2.0
    even = np.isneginf(f) or int(np.float32(f).view(np.uint32)) & 1 == 0
    return ("<=" if even else "<"), midpoint


def _names(given: Sequence[str] | None, count: int, prefix: str, what: str) -> list[str]:
    if given is None:
        return [f"{prefix}{i}" for i in range(count)]
    names = [str(n) for n in given]
    if len(names) != count:
        raise IRError(f"expected {count} {what} names, got {len(names)}")
    return names


def from_sklearn(
    estimator: Any,
    feature_names: Sequence[str] | None = None,
    *,
    output_names: Sequence[str] | None = None,
    action_names: Sequence[str] | None = None,
    domain: Bounds | None = None,
    units: Mapping[str, str] | None = None,
    name: str | None = None,
) -> Policy:
    """IR policy of a fitted ``DecisionTreeRegressor`` (one or more outputs, constant
    leaves) or ``DecisionTreeClassifier`` (one output, categorical leaves over the classes).

    ``feature_names`` default to the estimator's ``feature_names_in_`` or x0, x1, ...;
    ``output_names`` to y0, y1, ...; ``action_names`` to the class labels as text.
    ``domain`` maps input names to closed (low, high) bounds (None: unbounded; unlisted
    inputs are unbounded); ``units`` maps input or output names to units.
    Python API only: the command line never loads pickles.
    """
    from sklearn.tree import BaseDecisionTree, DecisionTreeClassifier

    if not isinstance(estimator, BaseDecisionTree):
        raise IRError(f"expected a scikit-learn decision tree, got {type(estimator).__name__}")
    tree = getattr(estimator, "tree_", None)
    if tree is None:
        raise IRError("the estimator is not fitted")
    n_features = int(tree.n_features)
    if feature_names is None and hasattr(estimator, "feature_names_in_"):
        feature_names = list(estimator.feature_names_in_)
    inputs_names = _names(feature_names, n_features, "x", "feature")
    units = dict(units or {})
    domain = dict(domain or {})
    unknown = sorted(set(domain) - set(inputs_names))
    if unknown:
        raise IRError(f"domain names unknown inputs: {', '.join(unknown)}")
    inputs = [Input(n, units.get(n, ""), *domain.get(n, (None, None))) for n in inputs_names]

    classifier = isinstance(estimator, DecisionTreeClassifier)
    if classifier and tree.n_outputs != 1:
        raise IRError("multi-output classifiers are not supported (the IR has one action)")
    values = np.asarray(tree.value)
    if classifier:
        if output_names is not None:
            raise IRError("output_names is for regressors; a classifier has action_names")
        labels = [str(c) for c in estimator.classes_]
        actions = (
            labels if action_names is None else _names(action_names, len(labels), "", "action")
        )
        outputs: list[Output] = []
    else:
        if action_names is not None:
            raise IRError("action_names is for classifiers; a regressor has output_names")
        actions = None
        out_names = _names(output_names, int(tree.n_outputs), "y", "output")
        outputs = [Output(n, units.get(n, "")) for n in out_names]
    unknown_units = sorted(set(units) - set(inputs_names) - {o.name for o in outputs})
    if unknown_units:
        raise IRError(f"units names unknown inputs or outputs: {', '.join(unknown_units)}")

    # scikit-learn numbers a node when it is created, after its parent: its ids already
    # satisfy the IR's "children after parent" rule, so nodes keep their ids.
    nodes: list[Node] = []
    for k in range(int(tree.node_count)):
        if tree.children_left[k] == -1:
            if classifier:
                probs = values[k, 0, : len(labels)]  # as many as actions
                total = float(probs.sum())
                if abs(total - 1.0) > PROB_SUM_TOLERANCE:
                    probs = probs / total
                nodes.append(CategoricalLeaf(tuple(float(p) for p in probs)))
            else:
                nodes.append(ConstantLeaf(tuple(float(v) for v in values[k, :, 0])))
            continue
        op, threshold = _f32_threshold(tree.threshold[k])
        nodes.append(
            Split(
                int(tree.feature[k]),
                op,
                threshold,
                int(tree.children_left[k]),
                int(tree.children_right[k]),
            )
        )
    kind = "DecisionTreeClassifier" if classifier else "DecisionTreeRegressor"
    return Policy(
        name=name or type(estimator).__name__,
        inputs=tuple(inputs),
        outputs=tuple(outputs),
        actions=None if actions is None else tuple(actions),
        nodes=tuple(nodes),
        metadata={
            "source": "sklearn",
            "estimator": kind,
            "threshold_rule": "float32(x) <= t rewritten exactly for float64 x",
            "nan_routing": "the IR sends NaN to the false child; scikit-learn routes "
            "missing values per node",
        },
    )
