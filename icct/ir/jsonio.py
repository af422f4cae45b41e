"""JSON form of the IR: strict loading, canonical bit-exact writing, content digest.

``dumps`` writes floats with ``repr`` (shortest text that reads back to the same double),
``null`` for unbounded domain ends, one node per line, keys in a fixed order; so
``loads(dumps(p)) == p`` and ``dumps(loads(s)) == s`` for every canonical text ``s``.
"""

from __future__ import annotations

import builtins
import gc
import json
import math
import os
import re
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import cache
from typing import Any, cast

from ..files import read_bytes, write_text_atomic
from .errors import IRError
from .model import (
    FORMAT,
    VERSION,
    CategoricalLeaf,
    ConstantLeaf,
    Input,
    LinearLeaf,
    LinearOutput,
    Node,
    Op,
    Output,
    Policy,
    Role,
    Split,
    Term,
    Transform,
    TransformKind,
    thaw,
)
from .validate import MAX_INT_DIGITS

_MAX_EXACT_INT = 2**53


class _Bad:
    """A value the JSON decoder must not turn into a number or an object; reported with its
    JSON path by ``_check_tokens`` once the document is decoded."""

    def __init__(self, message: str) -> None:
        self.message = message


class _Object(dict[str, Any]):
    """A decoded JSON object that remembers a key it saw twice."""

    duplicate: str | None = None


def _constant(token: str) -> _Bad:
    return _Bad(
        f"{token} is not valid JSON (JSON has no NaN or infinity; use null for an "
        "unbounded domain end)"
    )


def _object(pairs: list[tuple[str, Any]]) -> _Object:
    obj = _Object()
    for key, value in pairs:
        if key in obj and obj.duplicate is None:
            obj.duplicate = key
        obj[key] = value
    return obj


def _parse_float(text: str) -> float | _Bad:
    value = float(text)
    if not math.isfinite(value):
        return _Bad(f"number {text} is out of the float64 range")
    return value


def _parse_int(text: str) -> int | float | _Bad:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        return _Bad(f"integer literal with more than {MAX_INT_DIGITS} digits")
    if text == "-0":
        return -0.0  # keep the sign of a negative zero written without a fraction
    return int(text)


def _check_tokens(doc: Any) -> None:
    """Raise IRError at the JSON path of the first NaN/infinity token, out-of-range number
    or duplicate key anywhere in the document."""
    stack: list[tuple[Any, str]] = [(doc, "$")]
    while stack:
        value, path = stack.pop()
        if isinstance(value, _Bad):
            raise IRError(value.message, path)
        if isinstance(value, _Object):
            if value.duplicate is not None:
                raise IRError(f"duplicate key {value.duplicate!r} in one object", path)
            stack.extend((v, f"{path}.{k}") for k, v in reversed(value.items()))
        elif isinstance(value, list):
            stack.extend((v, f"{path}[{i}]") for i, v in reversed(list(enumerate(value))))


class _Reader:
    """Typed access to a decoded JSON document, with the JSON path in every error."""

    def obj(
        self, value: Any, path: str, required: tuple[str, ...], optional: tuple[str, ...] = ()
    ) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise IRError(f"expected an object, got {_kind(value)}", path)
        for key in required:
            if key not in value:
                raise IRError(f"missing field {key!r}", path)
        allowed = set(required) | set(optional)
        for key in value:
            if key not in allowed:
                raise IRError(
                    f"unknown field {key!r} (allowed: {', '.join(sorted(allowed))})",
                    f"{path}.{key}",
                )
        return value

    def list(self, value: Any, path: str) -> list[Any]:
        if not isinstance(value, list):
            raise IRError(f"expected a list, got {_kind(value)}", path)
        return value

    def str(self, value: Any, path: builtins.str) -> builtins.str:
        if not isinstance(value, str):
            raise IRError(f"expected a string, got {_kind(value)}", path)
        return value

    def num(self, value: Any, path: builtins.str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise IRError(f"expected a number, got {_kind(value)}", path)
        try:
            as_float = float(value)
        except OverflowError:
            raise IRError("integer is out of the float64 range", path) from None
        if isinstance(value, int) and abs(value) > _MAX_EXACT_INT and as_float != value:
            raise IRError(f"integer {value} is not exactly representable as a float64", path)
        return as_float

    def opt_num(self, value: Any, path: builtins.str) -> float | None:
        return None if value is None else self.num(value, path)

    def int(self, value: Any, path: builtins.str) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise IRError(f"expected an integer, got {_kind(value)}", path)
        return value


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    for kind, name in (
        (bool, "a boolean"),
        (int, "an integer"),
        (float, "a number"),
        (str, "a string"),
        (list, "a list"),
        (dict, "an object"),
    ):
        if isinstance(value, kind):
            return name
    return type(value).__name__


def _transform(r: _Reader, value: Any, path: str) -> Transform:
    kind = r.str(r.obj(value, path, ("kind",), ("low", "high"))["kind"], f"{path}.kind")
    if kind == "identity":
        r.obj(value, path, ("kind",))
        return Transform()
    if kind in ("clip", "tanh_affine"):
        r.obj(value, path, ("kind", "low", "high"))
        # cast: kind is one of the two literals just tested (``in`` does not narrow a str)
        return Transform(
            cast(TransformKind, kind),
            r.num(value["low"], f"{path}.low"),
            r.num(value["high"], f"{path}.high"),
        )
    raise IRError(f"unknown transform kind {kind!r} (identity, clip, tanh_affine)", f"{path}.kind")


def _input(r: _Reader, value: Any, path: str) -> Input:
    d = r.obj(value, path, ("name",), ("unit", "low", "high", "role", "description"))
    return Input(
        name=r.str(d["name"], f"{path}.name"),
        unit=r.str(d.get("unit", ""), f"{path}.unit"),
        low=r.opt_num(d.get("low"), f"{path}.low"),
        high=r.opt_num(d.get("high"), f"{path}.high"),
        role=cast(Role, r.str(d.get("role", "state"), f"{path}.role")),  # check_policy checks it
        description=None
        if d.get("description") is None
        else r.str(d["description"], f"{path}.description"),
    )


def _output(r: _Reader, value: Any, path: str) -> Output:
    d = r.obj(value, path, ("name",), ("unit", "transform", "description"))
    return Output(
        name=r.str(d["name"], f"{path}.name"),
        unit=r.str(d.get("unit", ""), f"{path}.unit"),
        transform=Transform()
        if d.get("transform") is None
        else _transform(r, d["transform"], f"{path}.transform"),
        description=None
        if d.get("description") is None
        else r.str(d["description"], f"{path}.description"),
    )


def _leaf(r: _Reader, value: Any, path: str) -> Node:
    kind = r.str(
        r.obj(value, path, ("kind",), ("values", "outputs", "probs"))["kind"], f"{path}.kind"
    )
    if kind == "constant":
        d = r.obj(value, path, ("kind", "values"))
        vals = r.list(d["values"], f"{path}.values")
        return ConstantLeaf(tuple(r.num(v, f"{path}.values[{k}]") for k, v in enumerate(vals)))
    if kind == "linear":
        d = r.obj(value, path, ("kind", "outputs"))
        outs = []
        for j, o in enumerate(r.list(d["outputs"], f"{path}.outputs")):
            opath = f"{path}.outputs[{j}]"
            od = r.obj(o, opath, ("bias",), ("terms",))
            terms = []
            for k, t in enumerate(r.list(od.get("terms", []), f"{opath}.terms")):
                tpath = f"{opath}.terms[{k}]"
                td = r.obj(t, tpath, ("feature", "coef"))
                terms.append(
                    Term(
                        r.int(td["feature"], f"{tpath}.feature"), r.num(td["coef"], f"{tpath}.coef")
                    )
                )
            outs.append(LinearOutput(r.num(od["bias"], f"{opath}.bias"), tuple(terms)))
        return LinearLeaf(tuple(outs))
    if kind == "categorical":
        d = r.obj(value, path, ("kind", "probs"))
        probs = r.list(d["probs"], f"{path}.probs")
        return CategoricalLeaf(tuple(r.num(p, f"{path}.probs[{k}]") for k, p in enumerate(probs)))
    raise IRError(f"unknown leaf kind {kind!r} (constant, linear, categorical)", f"{path}.kind")


def _node(r: _Reader, value: Any, path: str) -> Node:
    if isinstance(value, dict) and "leaf" in value:
        return _leaf(r, r.obj(value, path, ("leaf",))["leaf"], f"{path}.leaf")
    if isinstance(value, dict) and "split" in value:
        d = r.obj(value, path, ("split", "true", "false"))
        spath = f"{path}.split"
        s = r.obj(d["split"], spath, ("feature", "op", "threshold"))
        return Split(
            feature=r.int(s["feature"], f"{spath}.feature"),
            op=cast(Op, r.str(s["op"], f"{spath}.op")),  # check_policy checks it
            threshold=r.num(s["threshold"], f"{spath}.threshold"),
            true=r.int(d["true"], f"{path}.true"),
            false=r.int(d["false"], f"{path}.false"),
        )
    if isinstance(value, dict):
        raise IRError("a node needs either a 'split' (with 'true'/'false') or a 'leaf'", path)
    raise IRError(f"expected an object, got {_kind(value)}", path)


def from_document(doc: Any) -> Policy:
    """Policy from an already decoded JSON value (strictly checked)."""
    return _from_document(doc, None)


def _from_document(doc: Any, nodes: tuple[Node, ...] | None) -> Policy:
    """``from_document``, with the nodes already read when ``nodes`` is given (the fast
    path of ``loads``, whose document then holds ``"nodes": []``)."""
    r = _Reader()
    d = r.obj(
        doc,
        "$",
        ("format", "version", "name", "inputs", "outputs", "nodes"),
        ("description", "actions", "metadata"),
    )
    if d["format"] != FORMAT:
        raise IRError(f"format must be {FORMAT!r}, got {d['format']!r}", "$.format")
    if type(d["version"]) is not int or d["version"] != VERSION:
        raise IRError(
            f"unsupported version {d['version']!r} (this reader knows {VERSION})", "$.version"
        )
    actions = d.get("actions")
    if actions is not None:
        actions = tuple(
            r.str(a, f"$.actions[{k}]") for k, a in enumerate(r.list(actions, "$.actions"))
        )
    metadata = d.get("metadata", {})
    if not isinstance(metadata, dict):
        raise IRError(f"expected an object, got {_kind(metadata)}", "$.metadata")
    return Policy(
        name=r.str(d["name"], "$.name"),
        description=None
        if d.get("description") is None
        else r.str(d["description"], "$.description"),
        inputs=tuple(
            _input(r, v, f"$.inputs[{i}]") for i, v in enumerate(r.list(d["inputs"], "$.inputs"))
        ),
        outputs=tuple(
            _output(r, v, f"$.outputs[{j}]")
            for j, v in enumerate(r.list(d["outputs"], "$.outputs"))
        ),
        actions=actions,
        nodes=nodes
        if nodes is not None
        else tuple(
            _node(r, v, f"$.nodes[{i}]") for i, v in enumerate(r.list(d["nodes"], "$.nodes"))
        ),
        metadata=metadata,
    )


# The canonical layout ``dumps`` writes, read without building a JSON tree: one node per
# line in exactly the shapes below. Anything else (other spacing, integer thresholds,
# numbers out of range, a key order of its own) goes through the strict path unchanged,
# so the fast path accepts only what the strict one accepts, and gives the same policy.
_FLOAT = r"-?(?:0|[1-9][0-9]{0,16})(?:\.[0-9]+(?:[eE][-+]?[0-9]{1,3})?|[eE][-+]?[0-9]{1,3})"
_INDEX = r"(?:0|[1-9][0-9]{0,17})"
_FLOATS = rf"(?:{_FLOAT}(?:, {_FLOAT})*)?"
_NODE_LINES = (  # compiled on first use (by _node_lines): ~6 ms, which `icct info` notices
    rf'^    (?:\{{"split": \{{"feature": ({_INDEX}), "op": "(<=|<)", "threshold": ({_FLOAT})\}}, '
    rf'"true": ({_INDEX}), "false": ({_INDEX})\}}'
    rf'|\{{"leaf": \{{"kind": "constant", "values": (\[{_FLOATS}\])\}}\}}'
    rf'|\{{"leaf": \{{"kind": "categorical", "probs": (\[{_FLOATS}\])\}}\}}'
    rf'|(\{{"leaf": \{{"kind": "linear", "outputs": \[(?:'
    rf'\{{"bias": {_FLOAT}, "terms": \[(?:\{{"feature": {_INDEX}, "coef": {_FLOAT}\}}'
    rf'(?:, \{{"feature": {_INDEX}, "coef": {_FLOAT}\}})*)?\]\}}'
    rf'(?:, \{{"bias": {_FLOAT}, "terms": \[(?:\{{"feature": {_INDEX}, "coef": {_FLOAT}\}}'
    rf'(?:, \{{"feature": {_INDEX}, "coef": {_FLOAT}\}})*)?\]\}})*)?\]\}}\}}))'
    r"(?:,\n|\Z)"
)
_NODES_START = '\n  "nodes": [\n'
_NODES_END = "\n  ]"
_STRINGS_AND_BRACKETS = re.compile(r'"(?:[^"\\]|\\.)*"|[][{}]')
_FAST_MIN_CHARS = 1 << 16  # below this the strict path is as fast


@cache
def _node_lines() -> re.Pattern[str]:
    return re.compile(_NODE_LINES, re.MULTILINE)


def _fast_loads(text: str) -> Policy | None:
    """The policy of a canonical text, or None to take the strict path.

    Nodes are built without their constructors (``object.__new__`` and the instance
    dictionary): the regular expression has already given every field its final type, so
    the constructor's conversions would change nothing, and Policy validates them all."""
    start = text.find(_NODES_START)
    if start < 0:
        return None
    depth = 0  # the nesting depth at the "nodes" key: 1 means it is a top-level key
    for token in _STRINGS_AND_BRACKETS.findall(text, 0, start):
        if token in "[{":
            depth += 1
        elif token in "]}":
            depth -= 1
    end = text.find(_NODES_END, start + len(_NODES_START))
    if depth != 1 or end < 0:
        return None
    block = text[start + len(_NODES_START) : end]
    # each match is one whole line (from a line start to its separator): every line of
    # the block must match, so the counts must agree
    found = _node_lines().findall(block)
    if len(found) != block.count("\n") + 1:
        return None
    new = object.__new__
    new_node: Callable[[type[Node]], Node] = new
    finite = math.isfinite
    nodes: list[Node] = [
        new_node(
            Split
            if row[0]
            else ConstantLeaf
            if row[5]
            else CategoricalLeaf
            if row[6]
            else LinearLeaf
        )
        for row in found
    ]
    for node, (feature, op, t, true, false, constant, probs, linear) in zip(
        nodes, found, strict=True
    ):
        if feature:
            threshold = float(t)
            if not finite(threshold):
                return None  # a number beyond float64 (1e999): the strict path names it
            node.__dict__.update(
                feature=int(feature), op=op, threshold=threshold, true=int(true), false=int(false)
            )
        elif not linear:
            numbers = (constant or probs)[1:-1]  # without the brackets
            values = tuple(map(float, numbers.split(", "))) if numbers else ()
            if not all(map(finite, values)):
                return None
            node.__dict__["probs" if probs else "values"] = values
        else:
            outs = []
            for o in json.loads(linear)["leaf"]["outputs"]:  # the shape is known: no checks
                terms = []
                if not (finite(o["bias"]) and all(finite(t["coef"]) for t in o["terms"])):
                    return None
                for term in o["terms"]:
                    obj = new(Term)
                    obj.__dict__.update(feature=term["feature"], coef=term["coef"])
                    terms.append(obj)
                out = new(LinearOutput)
                out.__dict__.update(bias=o["bias"], terms=tuple(terms))
                outs.append(out)
            node.__dict__["outputs"] = tuple(outs)
    head = text[:start] + '\n  "nodes": []' + text[end + len(_NODES_END) :]
    try:
        doc = _decode(head)
    except IRError:  # reported by the strict path, at its place in the whole text
        return None
    if not isinstance(doc, dict) or doc.get("nodes") != []:
        return None
    return _from_document(doc, tuple(nodes))


def _decode(text: str) -> Any:
    """The JSON value of ``text``, strictly: IRError on anything JSON or float64 cannot
    hold, with its JSON path."""
    try:
        doc = json.loads(
            text,
            parse_constant=_constant,
            object_pairs_hook=_object,
            parse_float=_parse_float,
            parse_int=_parse_int,
        )
    except json.JSONDecodeError as exc:
        raise IRError(f"invalid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    except RecursionError:
        raise IRError("invalid JSON: nested too deeply") from None
    _check_tokens(doc)
    return doc


def loads(text: str | bytes) -> Policy:
    """Policy from JSON text; IRError (with the JSON path) on anything invalid."""
    if not isinstance(text, str | bytes | bytearray):
        raise IRError(f"expected JSON text (str or bytes), got {type(text).__name__}")
    if isinstance(text, bytes | bytearray):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise IRError(f"not UTF-8 text: {exc.reason} at byte {exc.start}") from None
    if len(text) < _FAST_MIN_CHARS:
        return from_document(_decode(text))
    with _collector_paused():
        policy = _fast_loads(text)
        return policy if policy is not None else from_document(_decode(text))


@contextmanager
def _collector_paused() -> Iterator[None]:
    """Python's cycle collector off while a big policy is built: it makes no cycles, and
    each pass of the collector would walk every object made so far (about a tenth of a
    100k-leaf load)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def load(path: str | os.PathLike[str]) -> Policy:
    """Policy from a JSON file; IRError names the file on any problem."""
    try:
        data = read_bytes(path)
    except OSError as exc:
        raise IRError(f"cannot read policy file {os.fspath(path)!r}: {exc.strerror}") from None
    try:
        return loads(data)
    except IRError as exc:
        raise IRError(exc.reason, exc.path, source=os.fspath(path)) from None


def _num(x: float | None) -> Any:
    return None if x is None else float(x)


def _transform_doc(t: Transform) -> dict[str, Any]:
    if t.kind == "identity":
        return {"kind": "identity"}
    low, high = t.ends()
    return {"kind": t.kind, "low": low, "high": high}


def _node_doc(node: Node) -> dict[str, Any]:
    if isinstance(node, Split):
        return {
            "split": {"feature": node.feature, "op": node.op, "threshold": float(node.threshold)},
            "true": node.true,
            "false": node.false,
        }
    if isinstance(node, ConstantLeaf):
        return {"leaf": {"kind": "constant", "values": [float(v) for v in node.values]}}
    if isinstance(node, LinearLeaf):
        return {
            "leaf": {
                "kind": "linear",
                "outputs": [
                    {
                        "bias": float(o.bias),
                        "terms": [{"feature": t.feature, "coef": float(t.coef)} for t in o.terms],
                    }
                    for o in node.outputs
                ],
            }
        }
    return {"leaf": {"kind": "categorical", "probs": [float(p) for p in node.probs]}}


def to_document(policy: Policy) -> dict[str, Any]:
    """The JSON value of a policy (plain dicts and lists, keys in canonical order)."""
    doc: dict[str, Any] = {"format": FORMAT, "version": VERSION, "name": policy.name}
    if policy.description is not None:
        doc["description"] = policy.description
    inputs = []
    for inp in policy.inputs:
        d = {
            "name": inp.name,
            "unit": inp.unit,
            "low": _num(inp.low),
            "high": _num(inp.high),
            "role": inp.role,
        }
        if inp.description is not None:
            d["description"] = inp.description
        inputs.append(d)
    outputs = []
    for out in policy.outputs:
        d = {"name": out.name, "unit": out.unit, "transform": _transform_doc(out.transform)}
        if out.description is not None:
            d["description"] = out.description
        outputs.append(d)
    doc["inputs"] = inputs
    doc["outputs"] = outputs
    doc["actions"] = None if policy.actions is None else list(policy.actions)
    doc["nodes"] = [_node_doc(n) for n in policy.nodes]
    doc["metadata"] = thaw(policy.metadata)
    return doc


def _line(value: Any) -> str:
    return json.dumps(value, ensure_ascii=False, allow_nan=False)


def dumps(policy: Policy) -> str:
    """Canonical JSON text: one input, output and node per line, ending in a newline."""
    doc = to_document(policy)
    parts = []
    for key, value in doc.items():
        if key in ("inputs", "outputs", "nodes") and value:
            items = ",\n".join(f"    {_line(v)}" for v in value)
            parts.append(f"  {_line(key)}: [\n{items}\n  ]")
        else:
            parts.append(f"  {_line(key)}: {_line(value)}")
    return "{\n" + ",\n".join(parts) + "\n}\n"


def dump(policy: Policy, path: str | os.PathLike[str]) -> None:
    """Write the canonical JSON atomically: the file is either fully written or untouched."""
    write_text_atomic(path, dumps(policy))


def digest(policy: Policy) -> str:
    """sha256 (hex) of the canonical JSON text: the identity generated code refers to."""
    import hashlib

    return hashlib.sha256(dumps(policy).encode("utf-8")).hexdigest()
