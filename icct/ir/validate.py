"""Semantic validation of a policy: the rules of docs/ir.md.

Every violation raises ``IRError`` naming the JSON path of the offending value. The JSON
loader checks types and shapes; these rules are checked for every ``Policy`` constructed,
whether it came from a file, a learner or a tree operation.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Mapping
from itertools import chain, compress
from typing import TYPE_CHECKING, cast

from .errors import IRError
from .model import (
    OPS,
    ROLES,
    TRANSFORM_KINDS,
    CategoricalLeaf,
    ConstantLeaf,
    LinearLeaf,
    Split,
)

if TYPE_CHECKING:
    from .model import Input, Output, Policy

PROB_SUM_TOLERANCE = 1e-9
MAX_INT_DIGITS = 400  # longest integer literal a policy file may hold


def _finite(value: object, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise IRError(f"expected a number, got {type(value).__name__}", path)
    try:
        number = float(value)
    except OverflowError:
        raise IRError("integer is out of the float64 range", path) from None
    if not math.isfinite(number):
        raise IRError(f"expected a finite number, got {value!r}", path)
    return number


def _index(value: object, path: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise IRError(f"expected an integer index, got {type(value).__name__}", path)
    return value


def _text(value: object, path: str) -> str:
    """A string that can be written as UTF-8 (no lone surrogates from \\ud800 escapes)."""
    if not isinstance(value, str):
        raise IRError(f"expected a string, got {type(value).__name__}", path)
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        raise IRError("not valid Unicode text (a lone surrogate escape)", path) from None
    return value


def _name(value: object, path: str) -> str:
    name = _text(value, path)
    if not name.strip():
        raise IRError("name must not be empty", path)
    if name != name.strip():
        raise IRError(f"name {name!r} must not start or end with whitespace", path)
    return name


def _unique(names: list[str], path: str, what: str) -> None:
    seen: dict[str, int] = {}
    for i, name in enumerate(names):
        if name in seen:
            raise IRError(
                f"duplicate {what} name {name!r} (also at index {seen[name]})", f"{path}[{i}].name"
            )
        seen[name] = i


def _check_input(inp: Input, path: str) -> None:
    _name(inp.name, f"{path}.name")
    _text(inp.unit, f"{path}.unit")
    if inp.description is not None:
        _text(inp.description, f"{path}.description")
    low = None if inp.low is None else _finite(inp.low, f"{path}.low")
    high = None if inp.high is None else _finite(inp.high, f"{path}.high")
    if low is not None and high is not None and low > high:
        raise IRError(f"empty domain: low {low!r} > high {high!r}", f"{path}.low")
    if inp.role not in ROLES:
        raise IRError(f"role must be one of {', '.join(ROLES)}, got {inp.role!r}", f"{path}.role")


def _check_output(out: Output, path: str) -> None:
    _name(out.name, f"{path}.name")
    _text(out.unit, f"{path}.unit")
    if out.description is not None:
        _text(out.description, f"{path}.description")
    t, tpath = out.transform, f"{path}.transform"
    if t.kind not in TRANSFORM_KINDS:
        raise IRError(
            f"kind must be one of {', '.join(TRANSFORM_KINDS)}, got {t.kind!r}", f"{tpath}.kind"
        )
    if t.kind == "identity":
        if t.low is not None or t.high is not None:
            raise IRError("an identity transform takes no low/high", tpath)
        return
    low = _finite(t.low, f"{tpath}.low")
    high = _finite(t.high, f"{tpath}.high")
    if t.kind == "clip" and low > high:
        raise IRError(f"clip needs low <= high, got {low!r} > {high!r}", f"{tpath}.low")
    if t.kind == "tanh_affine" and not low < high:
        raise IRError(f"tanh_affine needs low < high, got {low!r} >= {high!r}", f"{tpath}.low")
    if t.kind == "tanh_affine" and not math.isfinite(high - low):
        raise IRError(
            f"tanh_affine span high - low overflows float64 ({low!r}, {high!r})", f"{tpath}.high"
        )


def _check_leaf(node: object, path: str, n_in: int, n_out: int, n_act: int | None) -> None:
    if isinstance(node, CategoricalLeaf):
        if n_act is None:
            raise IRError("categorical leaf in a continuous policy (actions is null)", path)
        if len(node.probs) != n_act:
            raise IRError(
                f"expected {n_act} probs (one per action), got {len(node.probs)}", f"{path}.probs"
            )
        for k, p in enumerate(node.probs):
            if _finite(p, f"{path}.probs[{k}]") < 0:
                raise IRError(f"probability must be >= 0, got {p!r}", f"{path}.probs[{k}]")
        total = math.fsum(node.probs)
        if abs(total - 1.0) > PROB_SUM_TOLERANCE:
            raise IRError(
                f"probs must sum to 1 (within {PROB_SUM_TOLERANCE}), got {total!r}", f"{path}.probs"
            )
        return
    if n_act is not None:
        raise IRError("a discrete policy needs categorical leaves", f"{path}.kind")
    if isinstance(node, ConstantLeaf):
        if len(node.values) != n_out:
            raise IRError(
                f"expected {n_out} values (one per output), got {len(node.values)}",
                f"{path}.values",
            )
        for k, v in enumerate(node.values):
            _finite(v, f"{path}.values[{k}]")
        return
    if isinstance(node, LinearLeaf):
        if len(node.outputs) != n_out:
            raise IRError(f"expected {n_out} outputs, got {len(node.outputs)}", f"{path}.outputs")
        for j, lo in enumerate(node.outputs):
            opath = f"{path}.outputs[{j}]"
            _finite(lo.bias, f"{opath}.bias")
            seen: set[int] = set()
            for k, term in enumerate(lo.terms):
                tpath = f"{opath}.terms[{k}]"
                f = _index(term.feature, f"{tpath}.feature")
                if not 0 <= f < n_in:
                    raise IRError(
                        f"feature {f} out of range (policy has {n_in} inputs)", f"{tpath}.feature"
                    )
                if f in seen:
                    raise IRError(
                        f"feature {f} appears twice in one linear output", f"{tpath}.feature"
                    )
                seen.add(f)
                _finite(term.coef, f"{tpath}.coef")
        return
    raise IRError(f"not a node: {type(node).__name__}", path)


def _plainly_valid(policy: Policy) -> bool:
    """True only when ``_check_nodes`` would find nothing wrong, checked a rule at a time
    over all nodes at once (what large trees need); False sends the nodes through the
    node-by-node check, which names the first problem. Linear leaves always go through
    ``_check_leaf`` itself."""
    nodes = policy.nodes
    count = len(nodes)
    n_in, n_out = len(policy.inputs), len(policy.outputs)
    n_act = None if policy.actions is None else len(policy.actions)
    kinds = list(map(type, nodes))
    kind_set = set(kinds)
    if not kind_set <= {Split, ConstantLeaf, LinearLeaf, CategoricalLeaf}:
        return False
    is_split = [kind is Split for kind in kinds]
    splits = cast("list[Split]", list(compress(nodes, is_split)))
    ids = list(compress(range(count), is_split))
    features = [s.feature for s in splits]
    thresholds = [s.threshold for s in splits]
    trues = [s.true for s in splits]
    falses = [s.false for s in splits]
    if splits and not (
        set(map(type, features)) == {int}
        and min(features) >= 0
        and max(features) < n_in
        and {s.op for s in splits} <= set(OPS)
        and set(map(type, thresholds)) <= {float}
        and all(map(math.isfinite, thresholds))
        and set(map(type, trues)) | set(map(type, falses)) == {int}
        and all(map(operator.gt, trues, ids))
        and all(map(operator.gt, falses, ids))
        and max(trues) < count
        and max(falses) < count
    ):
        return False
    children = set(trues + falses)
    if len(children) != 2 * len(splits) or len(children) != count - 1:
        return False  # a node with two parents, or one no split refers to
    constants = [node.values for node in nodes if type(node) is ConstantLeaf]
    probs = [node.probs for node in nodes if type(node) is CategoricalLeaf]
    if (constants or LinearLeaf in kind_set) and n_act is not None:
        return False
    if probs and n_act is None:
        return False
    for groups, size in ((constants, n_out), (probs, n_act)):
        if not groups:
            continue
        if set(map(len, groups)) != {size}:
            return False
        flat = list(chain.from_iterable(groups))
        if not (set(map(type, flat)) <= {float} and all(map(math.isfinite, flat))):
            return False
    if probs and (
        min(v for group in probs for v in group) < 0
        or any(abs(math.fsum(group) - 1.0) > PROB_SUM_TOLERANCE for group in probs)
    ):
        return False
    if LinearLeaf in kind_set:
        for i, kind in enumerate(kinds):
            if kind is LinearLeaf:
                _check_leaf(nodes[i], f"$.nodes[{i}].leaf", n_in, n_out, n_act)
    return True


def _check_nodes(policy: Policy) -> None:
    nodes = policy.nodes
    if not nodes:
        raise IRError("a policy needs at least one node", "$.nodes")
    if _plainly_valid(policy):
        return
    n_in, n_out = len(policy.inputs), len(policy.outputs)
    n_act = None if policy.actions is None else len(policy.actions)
    parent: dict[int, int] = {}
    for i, node in enumerate(nodes):
        path = f"$.nodes[{i}]"
        if not isinstance(node, Split):
            _check_leaf(node, f"{path}.leaf", n_in, n_out, n_act)
            continue
        f = _index(node.feature, f"{path}.split.feature")
        if not 0 <= f < n_in:
            raise IRError(
                f"feature {f} out of range (policy has {n_in} inputs)", f"{path}.split.feature"
            )
        if node.op not in OPS:
            raise IRError(
                f"op must be one of {', '.join(OPS)}, got {node.op!r}", f"{path}.split.op"
            )
        _finite(node.threshold, f"{path}.split.threshold")
        for side in ("true", "false"):
            child = _index(getattr(node, side), f"{path}.{side}")
            if not i < child < len(nodes):
                raise IRError(
                    f"child {child} must be greater than its parent {i} and "
                    f"less than the node count {len(nodes)}",
                    f"{path}.{side}",
                )
            if child in parent:
                raise IRError(
                    f"node {child} is already a child of node {parent[child]}", f"{path}.{side}"
                )
            parent[child] = i
    for i in range(1, len(nodes)):
        if i not in parent:
            raise IRError(f"node {i} is not referenced by any split", f"$.nodes[{i}]")


def _check_json(value: object, path: str) -> None:
    """Metadata must be plain JSON: objects with string keys, lists, strings, finite
    numbers, booleans and null."""
    if not isinstance(value, Mapping):
        raise IRError(f"metadata must be an object, got {type(value).__name__}", path)
    stack = [(value, path)]
    while stack:
        v, p = stack.pop()
        if isinstance(v, Mapping):
            for key, item in v.items():
                if not isinstance(key, str):
                    raise IRError("metadata keys must be strings", p)
                _text(key, p)
                stack.append((item, f"{p}.{key}"))
        elif isinstance(v, tuple | list):
            stack.extend((item, f"{p}[{k}]") for k, item in enumerate(v))
        elif isinstance(v, str):
            _text(v, p)
        elif isinstance(v, float) and not math.isfinite(v):
            raise IRError(f"metadata numbers must be finite, got {v!r}", p)
        elif isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10**MAX_INT_DIGITS:
            raise IRError(f"integer with more than {MAX_INT_DIGITS} digits", p)
        elif v is not None and not isinstance(v, str | int | float):
            raise IRError(f"metadata must be plain JSON, got {type(v).__name__}", p)


def check_policy(policy: Policy) -> None:
    """Raise IRError (with the JSON path) unless ``policy`` satisfies every IR rule."""
    _name(policy.name, "$.name")
    if policy.description is not None:
        _text(policy.description, "$.description")
    for i, inp in enumerate(policy.inputs):
        _check_input(inp, f"$.inputs[{i}]")
    for j, out in enumerate(policy.outputs):
        _check_output(out, f"$.outputs[{j}]")
    _unique([i.name for i in policy.inputs], "$.inputs", "input")
    _unique([o.name for o in policy.outputs], "$.outputs", "output")
    input_names = {i.name for i in policy.inputs}
    for j, out in enumerate(policy.outputs):
        if out.name in input_names:
            raise IRError(
                f"output name {out.name!r} is also an input name "
                "(properties refer to both by name)",
                f"$.outputs[{j}].name",
            )
    if policy.actions is None:
        if not policy.outputs:
            raise IRError(
                "a continuous policy (actions null) needs at least one output", "$.outputs"
            )
    else:
        if policy.outputs:
            raise IRError("a discrete policy (actions set) must have outputs []", "$.outputs")
        if not policy.actions:
            raise IRError("actions must be null or a non-empty list", "$.actions")
        for k, a in enumerate(policy.actions):
            _name(a, f"$.actions[{k}]")
        seen: dict[str, int] = {}
        for k, a in enumerate(policy.actions):
            if a in seen:
                raise IRError(
                    f"duplicate action name {a!r} (also at index {seen[a]})", f"$.actions[{k}]"
                )
            seen[a] = k
    _check_nodes(policy)
    _check_json(policy.metadata, "$.metadata")
