"""The reference evaluator: the one definition of what a policy computes.

Semantics (docs/ir.md): inputs are converted to float64 and compared in float64
against the stored thresholds; NaN compares false and goes to the ``false`` child. A linear
leaf computes ``((bias + c0·x0) + c1·x1) + ...`` in float64, in the order of its terms; the
output transform is applied last (NaN leaf values stay NaN through every transform; tanh is
the C library's, as generated C calls it). A discrete policy deploys the argmax of the leaf's
probabilities, lowest index on ties.

Batches are evaluated level by level with numpy: every split ``x < t`` is rewritten as the
equivalent ``x <= nextafter(t, -inf)`` (identical for every float64 ``x``, NaN included), and
leaves point to themselves, so one gather-and-compare per tree level routes the whole batch.
A few rows (up to ``_FEW``) are routed and summed one Python float at a time instead, from
the nodes themselves, with the same float64 operations in the same order (Python floats
are IEEE doubles): less than the numpy calls, and the tables, would cost.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np

from .errors import IRError
from .model import (
    CategoricalLeaf,
    ConstantLeaf,
    LinearLeaf,
    LinearOutput,
    Policy,
    Split,
    Transform,
)
from .tables import leaf_table

_CHUNK = 1 << 15
_FEW = 16  # batches up to this many rows take the scalar path


@dataclass(frozen=True)
class _Routing:
    """Flat arrays for batch routing; leaves are self-loops."""

    feature: np.ndarray  # (N,) intp; 0 for leaves
    threshold: np.ndarray  # (N,) float64, "<=" form; +inf for leaves
    children: np.ndarray  # (2N,) intp: [2i] false child, [2i+1] true child
    depth: int
    leaf_number: np.ndarray  # (N,) intp: position among leaves, -1 for splits


def _routing(policy: Policy) -> _Routing:
    return policy.memo("ir.routing", lambda: _build_routing(policy))


def _build_routing(policy: Policy) -> _Routing:
    nodes = policy.nodes
    n = len(nodes)
    feature = np.zeros(n, dtype=np.intp)
    threshold = np.full(n, np.inf)
    children = np.repeat(np.arange(n, dtype=np.intp), 2)
    leaf_number = np.full(n, -1, dtype=np.intp)
    depth = np.zeros(n, dtype=np.intp)
    leaves = 0
    for i, node in enumerate(nodes):
        if isinstance(node, Split):
            feature[i] = node.feature
            t = float(node.threshold)
            threshold[i] = t if node.op == "<=" else math.nextafter(t, -math.inf)
            children[2 * i] = node.false
            children[2 * i + 1] = node.true
            depth[node.true] = depth[node.false] = depth[i] + 1
        else:
            leaf_number[i] = leaves
            leaves += 1
    return _Routing(feature, threshold, children, int(depth.max()), leaf_number)


def as_inputs(policy: Policy, x: Any) -> tuple[np.ndarray, bool]:
    """``x`` as a float64 (B, n) array, and whether it was a single input.

    Named inputs are taken by name, whatever their order: a table whose columns are named
    (a pandas DataFrame, or anything with string ``columns`` and ``x[name]``), a pandas
    Series with a string index (one input), a numpy structured array or record, or a
    mapping name -> value or array. Missing or extra names are an IRError. Anything else
    is taken by position: shape (n,) or (batch, n).
    """
    named = _columns(x)
    if named is not None:
        return _by_name(policy, named, _is_single(x, named))
    try:
        raw = np.asarray(x)
        if raw.dtype.kind not in "biuf":
            raise TypeError(f"got {raw.dtype} values")
        arr = raw.astype(np.float64, copy=False)
    except (TypeError, ValueError, OverflowError) as exc:
        raise IRError(f"inputs must be real numbers: {exc}") from None
    n = len(policy.inputs)
    if arr.ndim == 1 and arr.shape[0] == n:
        return arr.reshape(1, n), True
    if arr.ndim == 2 and arr.shape[1] == n:
        return arr, False
    raise IRError(
        f"expected {n} inputs per row (shape ({n},) or (batch, {n})), got shape {arr.shape}"
    )


def _columns(x: Any) -> dict[Any, Any] | None:
    """The named columns of ``x`` (label -> values), or None when ``x`` is positional.

    pandas is never imported: an object can only be a pandas Series if pandas is loaded.
    """
    if isinstance(x, Mapping):
        return dict(x)
    if isinstance(x, np.ndarray | np.void) and x.dtype.names is not None:
        return {name: x[name] for name in x.dtype.names}
    if isinstance(x, np.ndarray):
        return None
    pandas = sys.modules.get("pandas")
    if pandas is not None and isinstance(x, pandas.Series):
        labels = list(x.index)
        if not any(isinstance(label, str) for label in labels):
            return None
        _check_labels(labels, "index")
        return {label: x[label] for label in labels}
    columns = getattr(x, "columns", None)
    if columns is None or isinstance(x, str | bytes):
        return None
    try:
        labels = list(columns)
    except TypeError:
        return None
    if not any(isinstance(label, str) for label in labels):
        return None  # e.g. a DataFrame built from an array: columns 0, 1, ...: by position
    _check_labels(labels, "columns")
    return {label: x[label] for label in labels}


def _check_labels(labels: list[Any], what: str) -> None:
    if not all(isinstance(label, str) for label in labels):
        raise IRError(f"input {what} mix names and positions: {labels!r}")
    if len(set(labels)) != len(labels):
        twice = sorted({label for label in labels if labels.count(label) > 1})
        raise IRError(f"input {what} name {', '.join(map(repr, twice))} more than once")


def _is_single(x: Any, named: dict[Any, Any]) -> bool:
    pandas = sys.modules.get("pandas")
    if pandas is not None and isinstance(x, pandas.Series):
        return True
    if isinstance(x, np.ndarray | np.void) and x.dtype.names is not None:
        return np.ndim(x) == 0
    if isinstance(x, Mapping):
        return all(np.ndim(v) == 0 for v in named.values())
    return False  # a table: a batch, even of one row


def _by_name(policy: Policy, named: dict[Any, Any], single: bool) -> tuple[np.ndarray, bool]:
    names = policy.input_names
    missing = [n for n in names if n not in named]
    extra = [label for label in named if label not in set(names)]
    if missing or extra:
        parts = []
        if missing:
            parts.append(f"missing inputs: {', '.join(map(repr, missing))}")
        if extra:
            parts.append(f"unknown names: {', '.join(map(repr, extra))}")
        raise IRError(
            f"inputs given by name do not match the policy ({'; '.join(parts)}); "
            f"its inputs are: {', '.join(names)}"
        )
    columns = []
    for name in names:
        try:
            col = np.asarray(named[name])
            if col.dtype.kind not in "biuf":
                raise TypeError(f"got {col.dtype} values")
            columns.append(col.astype(np.float64, copy=False))
        except (TypeError, ValueError, OverflowError) as exc:
            raise IRError(f"input {name!r} must be real numbers: {exc}") from None
    shapes = {c.shape for c in columns}
    if len(shapes) > 1:
        sizes = ", ".join(f"{n!r} {c.shape}" for n, c in zip(names, columns, strict=True))
        raise IRError(f"inputs given by name have different shapes: {sizes}")
    shape = shapes.pop() if shapes else (() if single else (0,))
    if single and shape != ():
        raise IRError(f"one input given by name needs one number per name, got shape {shape}")
    if not single and len(shape) != 1:
        raise IRError(f"a batch given by name needs one 1-D column per name, got shape {shape}")
    rows = 1 if single else shape[0]
    X = np.column_stack(columns) if columns else np.empty((rows, 0))
    return X.reshape(rows, len(names)), single


def _route(policy: Policy, X: np.ndarray) -> np.ndarray:
    rows = X.shape[0]
    if rows <= _FEW:
        return np.array([_route_one(policy.nodes, x) for x in X.tolist()], dtype=np.intp)
    r = _routing(policy)
    node = np.zeros(rows, dtype=np.intp)
    if r.depth == 0 or rows == 0:
        return node
    flat = X.reshape(-1)
    base = np.arange(rows, dtype=np.intp) * X.shape[1]
    for _ in range(r.depth):
        go_true = flat[base + r.feature[node]] <= r.threshold[node]
        moved = r.children[2 * node + go_true]
        if np.array_equal(moved, node):  # only leaves map to themselves: all rows are done
            break
        node = moved
    return node


def _route_one(nodes: tuple[Any, ...], x: list[float]) -> int:
    i = 0
    node = nodes[0]
    while type(node) is Split:
        v = x[node.feature]
        i = (
            node.true
            if (v <= node.threshold if node.op == "<=" else v < node.threshold)
            else node.false
        )
        node = nodes[i]
    return i


def leaf_index(policy: Policy, x: Any) -> Any:
    """Node id of the leaf each input reaches: an int for one input, an array for a batch."""
    X, single = as_inputs(policy, x)
    nodes = _route(policy, X)
    return int(nodes[0]) if single else nodes


def path(policy: Policy, x: Any) -> list[int]:
    """Node ids visited by one input, root first, leaf last."""
    X, single = as_inputs(policy, x)
    if not single:
        raise IRError("path takes one input, not a batch")
    row = X[0]
    visited = [0]
    node = policy.nodes[0]
    while isinstance(node, Split):
        v = row[node.feature]
        nxt = (
            node.true
            if (v <= node.threshold if node.op == "<=" else v < node.threshold)
            else node.false
        )
        visited.append(nxt)
        node = policy.nodes[nxt]
    return visited


def tanh(u: np.ndarray) -> np.ndarray:
    """The C library's tanh (Python's ``math.tanh``), element by element.

    numpy's vectorized tanh differs from it by one ulp on many inputs, and by CPU; the
    reference uses the one that generated C code calls.
    """
    flat = np.asarray(u, dtype=np.float64).reshape(-1)
    out = np.fromiter(map(math.tanh, flat.tolist()), dtype=np.float64, count=flat.size)
    return out.reshape(np.shape(u))


def apply_transform(transform: Transform, u: np.ndarray) -> np.ndarray:
    """Deployed output y from leaf values u (float64; NaN stays NaN).

    clip: ``low if u < low else (high if u > high else u)``, so a value equal to a bound
    keeps its own sign of zero. tanh_affine: ``low + (0.5·(tanh(u) + 1))·(high − low)``;
    rounding can put y up to an ulp outside [low, high].
    """
    if transform.kind == "identity":
        return u
    low, high = transform.ends()
    if transform.kind == "clip":
        return np.where(u < low, low, np.where(u > high, high, u))
    return low + (0.5 * (tanh(u) + 1.0)) * (high - low)


def _leaf_values(policy: Policy, X: np.ndarray, leaf_numbers: np.ndarray) -> np.ndarray:
    table = leaf_table(policy)
    u = table.bias.take(leaf_numbers, axis=0)
    slots = table.slot_coef.shape[2]
    if slots == 0:
        return u
    flat = X.reshape(-1)
    base = (np.arange(X.shape[0], dtype=np.intp) * X.shape[1])[:, None]
    with np.errstate(invalid="ignore", over="ignore"):
        for s in range(slots):
            used = table.slot_used[:, :, s]
            if not used.any():
                continue
            feature = table.slot_feature[:, :, s].take(leaf_numbers, axis=0)
            term = table.slot_coef[:, :, s].take(leaf_numbers, axis=0) * flat[base + feature]
            if used.all():  # e.g. every e-feature ICCT leaf: no padding to skip
                u += term
            else:
                np.add(u, term, out=u, where=used.take(leaf_numbers, axis=0))
    return u


def _evaluate_rows(policy: Policy, X: np.ndarray, raw: bool) -> np.ndarray:
    if X.shape[0] <= _FEW:
        return _few_outputs(policy, X, _route(policy, X).tolist(), raw)
    return _leaf_outputs(policy, X, _routing(policy).leaf_number[_route(policy, X)], raw)


def _few_outputs(policy: Policy, X: np.ndarray, leaves: list[int], raw: bool) -> np.ndarray:
    """``_leaf_outputs`` for a few rows, read from the leaf nodes themselves (no tables):
    ``bias + c0*x[f0] + ...`` in stored order, one Python float (an IEEE double) at a
    time, then the same transforms; the argmax is the first largest probability."""
    nodes = policy.nodes
    if policy.is_discrete:
        # the leaves of a discrete policy are categorical, those of a continuous one
        # constant or linear (check_policy)
        probs = [cast(CategoricalLeaf, nodes[i]).probs for i in leaves]
        if raw:
            return np.array(probs, dtype=np.float64).reshape(len(leaves), -1)
        return np.array([max(range(len(p)), key=p.__getitem__) for p in probs], dtype=np.intp)
    values = _row_values(policy, X.tolist(), leaves, raw)
    return np.array(values, dtype=np.float64).reshape(len(leaves), len(policy.outputs))


def _row_values(
    policy: Policy, rows: list[list[float]], leaves: list[int], raw: bool
) -> list[Sequence[float]]:
    """Each row's leaf values (``raw``) or deployed outputs, computed by its leaf."""
    nodes = policy.nodes
    values: list[Sequence[float]] = []
    for x, i in zip(rows, leaves, strict=True):
        node = nodes[i]
        if isinstance(node, LinearLeaf):
            values.append([_leaf_sum(lin, x) for lin in node.outputs])
        else:
            values.append(cast(ConstantLeaf, node).values)
    if not raw:
        transforms = [out.transform for out in policy.outputs]
        values = [
            [_deployed_one(t, v) for t, v in zip(transforms, row, strict=True)] for row in values
        ]
    return values


def evaluate_rows(
    policy: Policy, rows: list[list[float]]
) -> tuple[list[int], list[Sequence[float]]]:
    """The reference evaluator on a few inputs given as lists of Python floats (the
    path ``evaluate`` takes for up to 16 rows, without the arrays): the leaf each row
    reaches and its deployed outputs there. For continuous policies; analyses that
    replay a handful of witnesses call it."""
    if policy.is_discrete:
        raise IRError("evaluate_rows is for continuous policies; use evaluate")
    leaves = [_route_one(policy.nodes, x) for x in rows]
    return leaves, _row_values(policy, rows, leaves, False)


def evaluate_row_outputs(
    policy: Policy, rows: list[list[float]], outputs: Sequence[int]
) -> tuple[list[int], list[float]]:
    """``evaluate_rows`` of one output per row, ``outputs[k]`` of ``rows[k]``: the same leaf
    and the same double, without the other outputs' sums and transforms. The replays of
    witnesses, each found for one output, call it."""
    if policy.is_discrete:
        raise IRError("evaluate_row_outputs is for continuous policies; use evaluate")
    nodes = policy.nodes
    transforms = [out.transform for out in policy.outputs]
    leaves, values = [], []
    for x, j in zip(rows, outputs, strict=True):
        i = _route_one(nodes, x)
        node = nodes[i]
        if isinstance(node, LinearLeaf):
            v = _leaf_sum(node.outputs[j], x)
        else:
            v = cast(ConstantLeaf, node).values[j]
        leaves.append(i)
        values.append(_deployed_one(transforms[j], v))
    return leaves, values


def _leaf_sum(lin: LinearOutput, x: list[float]) -> float:
    """``bias + c0*x[f0] + c1*x[f1] + ...``, left to right, one double at a time."""
    v = lin.bias
    for term in lin.terms:
        v = v + term.coef * x[term.feature]
    return v


def _deployed_one(transform: Transform, u: float) -> float:
    """``apply_transform`` of one Python float: the same float operations in the same
    order (the few-rows path; the tests hold the two bit-equal)."""
    if transform.kind == "identity":
        return u
    low, high = transform.ends()
    if transform.kind == "clip":
        return low if u < low else (high if u > high else u)
    return low + (0.5 * (math.tanh(u) + 1.0)) * (high - low)


def _leaf_outputs(policy: Policy, X: np.ndarray, leaf_numbers: np.ndarray, raw: bool) -> np.ndarray:
    if policy.is_discrete:
        table = leaf_table(policy)
        return table.bias[leaf_numbers] if raw else table.action[leaf_numbers]
    u = _leaf_values(policy, X, leaf_numbers)
    if raw:
        return u
    for j, out in enumerate(policy.outputs):
        u[:, j] = apply_transform(out.transform, u[:, j])
    return u


def evaluate(policy: Policy, x: Any, *, raw: bool = False) -> Any:
    """Deployed outputs of one input (shape (m,)) or a batch (shape (B, m)).

    Discrete policies give the action index (an int, or an int array for a batch).
    ``raw=True`` gives the leaf values before the transform (continuous) or the leaf's
    probabilities (discrete) instead.
    """
    X, single = as_inputs(policy, x)
    if X.shape[0] <= _CHUNK:
        result = _evaluate_rows(policy, X, raw)
    else:
        result = np.concatenate(
            [_evaluate_rows(policy, X[i : i + _CHUNK], raw) for i in range(0, X.shape[0], _CHUNK)]
        )
    if not single:
        return result
    return int(result[0]) if result.ndim == 1 else result[0]


def evaluate_in_leaves(policy: Policy, X: Any, leaves: Any, *, raw: bool = False) -> np.ndarray:
    """Outputs of each row of the batch ``X`` computed by the leaf ``leaves[row]`` (node ids),
    exactly as ``evaluate`` computes them for an input that reaches that leaf.

    For analyses that already know the leaf (a point of its box): skips the routing.
    """
    X2, _ = as_inputs(policy, X)
    ids = np.asarray(leaves, dtype=np.intp)
    if (
        X2.shape[0] <= _FEW
        and ids.shape == (X2.shape[0],)
        and all(
            0 <= i < len(policy.nodes) and type(policy.nodes[i]) is not Split for i in ids.tolist()
        )
    ):
        return _few_outputs(policy, X2, ids.tolist(), raw)
    numbers = _routing(policy).leaf_number[ids]
    if X2.shape[0] != numbers.shape[0] or (numbers < 0).any():
        raise IRError("evaluate_in_leaves needs one leaf node id per row")
    return _leaf_outputs(policy, X2, numbers, raw)


def in_domain(policy: Policy, x: Any) -> Any:
    """Whether each input is finite and inside the declared domain (closed bounds)."""
    X, single = as_inputs(policy, x)
    ok = np.isfinite(X).all(axis=1)
    for i, inp in enumerate(policy.inputs):
        if inp.low is not None:
            ok &= X[:, i] >= inp.low
        if inp.high is not None:
            ok &= X[:, i] <= inp.high
    return bool(ok[0]) if single else ok
