"""Loader validation: one table row per rule of docs/ir.md, plus valid edge cases.

Every row mutates a valid base document (or its JSON text) and asserts that ``loads`` raises
``IRError`` naming the expected JSON path (``None`` for text-level errors) with a message
fragment. The valid edge cases assert acceptance and a bit-exact round trip.
"""

from __future__ import annotations

import copy
import json
import math
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from icct.ir import IRError, Policy, digest, dumps, load, loads

Doc = dict[str, Any]
Mutation = Callable[[Doc], "Doc | str | bytes"]

RAW = "@@RAW@@"  # a string value replaced by a raw JSON token after serialization


def continuous_base() -> Doc:
    """A valid continuous policy: 3 inputs (one unbounded, one half-bounded embedding),
    clip and tanh_affine outputs, both split ops, constant and linear leaves."""
    return {
        "format": "icct.tree",
        "version": 1,
        "name": "cont",
        "description": "a continuous base policy",
        "inputs": [
            {"name": "x", "unit": "m", "low": -1.0, "high": 1.0, "role": "state"},
            {"name": "v", "unit": "m/s", "low": None, "high": None},
            {
                "name": "e",
                "low": 0.0,
                "high": None,
                "role": "embedding",
                "description": "person embedding",
            },
        ],
        "outputs": [
            {
                "name": "force",
                "unit": "N",
                "transform": {"kind": "tanh_affine", "low": -3.0, "high": 3.0},
            },
            {"name": "torque", "transform": {"kind": "clip", "low": -1.0, "high": 1.0}},
        ],
        "actions": None,
        "nodes": [
            {"split": {"feature": 0, "op": "<=", "threshold": 0.5}, "true": 1, "false": 2},
            {"leaf": {"kind": "constant", "values": [0.1, -0.2]}},
            {"split": {"feature": 1, "op": "<", "threshold": -1.5}, "true": 3, "false": 4},
            {
                "leaf": {
                    "kind": "linear",
                    "outputs": [
                        {
                            "bias": 0.0,
                            "terms": [{"feature": 0, "coef": 1.0}, {"feature": 2, "coef": -2.5}],
                        },
                        {"bias": 1.0, "terms": []},
                    ],
                }
            },
            {"leaf": {"kind": "constant", "values": [1, 0]}},
        ],
        "metadata": {"source": "test"},
    }


def discrete_base() -> Doc:
    """A valid discrete policy: 2 inputs, 3 actions, categorical leaves."""
    return {
        "format": "icct.tree",
        "version": 1,
        "name": "disc",
        "inputs": [{"name": "a", "low": 0.0, "high": 10.0}, {"name": "b"}],
        "outputs": [],
        "actions": ["left", "stay", "right"],
        "nodes": [
            {"split": {"feature": 1, "op": "<", "threshold": 0.0}, "true": 1, "false": 2},
            {"leaf": {"kind": "categorical", "probs": [0.2, 0.3, 0.5]}},
            {"leaf": {"kind": "categorical", "probs": [1, 0, 0]}},
        ],
    }


BASES: dict[str, Callable[[], Doc]] = {"cont": continuous_base, "disc": discrete_base}


def _walk(doc: Any, keys: tuple[Any, ...]) -> Any:
    for key in keys:
        doc = doc[key]
    return doc


def setv(*keys: Any) -> Mutation:
    """Set ``doc[k0][k1]...[kn-1] = value`` (the last argument is the value)."""
    *path, last, value = keys

    def mutate(doc: Doc) -> Doc:
        _walk(doc, tuple(path))[last] = copy.deepcopy(value)
        return doc

    return mutate


def delete(*keys: Any) -> Mutation:
    """Delete ``doc[k0]...[kn]``."""
    *path, last = keys

    def mutate(doc: Doc) -> Doc:
        del _walk(doc, tuple(path))[last]
        return doc

    return mutate


def raw(*keys: Any) -> Mutation:
    """Put a raw JSON token (the last argument) at a place in the text: ``NaN``, ``1e400``."""
    *path, token = keys

    def mutate(doc: Doc) -> str:
        setv(*path, RAW)(doc)
        return json.dumps(doc).replace(json.dumps(RAW), token)

    return mutate


def text(fn: Callable[[str], str | bytes]) -> Mutation:
    """A mutation of the serialized JSON text."""
    return lambda doc: fn(json.dumps(doc))


def edit(fn: Callable[[Doc], None]) -> Mutation:
    """An arbitrary in-place edit of the document."""

    def mutate(doc: Doc) -> Doc:
        fn(doc)
        return doc

    return mutate


def _replace_once(old: str, new: str) -> Callable[[str], str]:
    def fn(s: str) -> str:
        assert old in s, old
        return s.replace(old, new, 1)

    return fn


def _dup_key(s: str) -> str:
    return _replace_once('"name": "cont"', '"name": "cont", "name": "cont"')(s)


def _bad_syntax(s: str) -> str:
    # Three lines; the stray comma is on line 3.
    return '{\n  "format": "icct.tree",\n  "version": 1,,\n  "name": "x"\n}'


N = ("nodes",)
SPLIT0 = ("nodes", 0, "split")
LIN = ("nodes", 3, "leaf")
TERM0 = ("nodes", 3, "leaf", "outputs", 0, "terms", 0)
TF0 = ("outputs", 0, "transform")
TF1 = ("outputs", 1, "transform")

# (id, base, mutation, expected path, message fragment)
CASES: list[tuple[str, str, Mutation, str | None, str]] = [
    # format / version
    ("format-wrong", "cont", setv("format", "icct.tre"), "$.format", "format must be"),
    ("format-number", "cont", setv("format", 1), "$.format", "format must be"),
    ("version-2", "cont", setv("version", 2), "$.version", "unsupported version"),
    ("version-0", "cont", setv("version", 0), "$.version", "unsupported version"),
    ("version-bool", "cont", setv("version", True), "$.version", "unsupported version"),
    ("version-string", "cont", setv("version", "1"), "$.version", "unsupported version"),
    ("version-null", "cont", setv("version", None), "$.version", "unsupported version"),
    ("version-float", "cont", setv("version", 1.0), "$.version", "unsupported version"),
    # missing required fields
    *[
        (f"missing-top-{k}", "cont", delete(k), "$", f"missing field '{k}'")
        for k in ("format", "version", "name", "inputs", "outputs", "nodes")
    ],
    (
        "missing-input-name",
        "cont",
        delete("inputs", 1, "name"),
        "$.inputs[1]",
        "missing field 'name'",
    ),
    (
        "missing-output-name",
        "cont",
        delete("outputs", 0, "name"),
        "$.outputs[0]",
        "missing field 'name'",
    ),
    (
        "missing-transform-kind",
        "cont",
        delete(*TF0, "kind"),
        "$.outputs[0].transform",
        "missing field 'kind'",
    ),
    (
        "missing-clip-high",
        "cont",
        delete(*TF1, "high"),
        "$.outputs[1].transform",
        "missing field 'high'",
    ),
    (
        "missing-tanh-low",
        "cont",
        delete(*TF0, "low"),
        "$.outputs[0].transform",
        "missing field 'low'",
    ),
    (
        "missing-split-true",
        "cont",
        delete("nodes", 0, "true"),
        "$.nodes[0]",
        "missing field 'true'",
    ),
    (
        "missing-split-false",
        "cont",
        delete("nodes", 2, "false"),
        "$.nodes[2]",
        "missing field 'false'",
    ),
    *[
        (
            f"missing-split-{k}",
            "cont",
            delete(*SPLIT0, k),
            "$.nodes[0].split",
            f"missing field '{k}'",
        )
        for k in ("feature", "op", "threshold")
    ],
    (
        "missing-split-and-leaf",
        "cont",
        setv("nodes", 1, {"kind": "constant"}),
        "$.nodes[1]",
        "needs either a 'split'",
    ),
    (
        "missing-leaf-kind",
        "cont",
        delete("nodes", 1, "leaf", "kind"),
        "$.nodes[1].leaf",
        "missing field 'kind'",
    ),
    (
        "missing-constant-values",
        "cont",
        delete("nodes", 1, "leaf", "values"),
        "$.nodes[1].leaf",
        "missing field 'values'",
    ),
    (
        "missing-linear-outputs",
        "cont",
        delete(*LIN, "outputs"),
        "$.nodes[3].leaf",
        "missing field 'outputs'",
    ),
    (
        "missing-linear-bias",
        "cont",
        delete(*LIN, "outputs", 1, "bias"),
        "$.nodes[3].leaf.outputs[1]",
        "missing field 'bias'",
    ),
    (
        "missing-term-coef",
        "cont",
        delete(*TERM0, "coef"),
        "$.nodes[3].leaf.outputs[0].terms[0]",
        "missing field 'coef'",
    ),
    (
        "missing-term-feature",
        "cont",
        delete(*TERM0, "feature"),
        "$.nodes[3].leaf.outputs[0].terms[0]",
        "missing field 'feature'",
    ),
    (
        "missing-categorical-probs",
        "disc",
        delete("nodes", 1, "leaf", "probs"),
        "$.nodes[1].leaf",
        "missing field 'probs'",
    ),
    # unknown fields
    ("unknown-top", "cont", setv("extra", 1), "$.extra", "unknown field 'extra'"),
    (
        "unknown-input",
        "cont",
        setv("inputs", 0, "min", 0),
        "$.inputs[0].min",
        "unknown field 'min'",
    ),
    (
        "unknown-output",
        "cont",
        setv("outputs", 0, "scale", 2),
        "$.outputs[0].scale",
        "unknown field 'scale'",
    ),
    (
        "unknown-transform",
        "cont",
        setv(*TF0, "gain", 2),
        "$.outputs[0].transform.gain",
        "unknown field 'gain'",
    ),
    (
        "unknown-split-node",
        "cont",
        setv("nodes", 0, "parent", 0),
        "$.nodes[0].parent",
        "unknown field 'parent'",
    ),
    (
        "unknown-split",
        "cont",
        setv(*SPLIT0, "negate", True),
        "$.nodes[0].split.negate",
        "unknown field 'negate'",
    ),
    (
        "unknown-leaf-node",
        "cont",
        setv("nodes", 1, "true", 2),
        "$.nodes[1].true",
        "unknown field 'true'",
    ),
    (
        "leaf-and-split",
        "cont",
        setv("nodes", 1, "split", {}),
        "$.nodes[1].split",
        "unknown field 'split'",
    ),
    (
        "unknown-leaf",
        "cont",
        setv("nodes", 1, "leaf", "weight", 1.0),
        "$.nodes[1].leaf.weight",
        "unknown field 'weight'",
    ),
    (
        "unknown-leaf-other-kind",
        "cont",
        setv("nodes", 1, "leaf", "probs", [1.0]),
        "$.nodes[1].leaf.probs",
        "unknown field 'probs'",
    ),
    (
        "unknown-linear-output",
        "cont",
        setv(*LIN, "outputs", 0, "scale", 1.0),
        "$.nodes[3].leaf.outputs[0].scale",
        "unknown field 'scale'",
    ),
    (
        "unknown-term",
        "cont",
        setv(*TERM0, "power", 2),
        "$.nodes[3].leaf.outputs[0].terms[0].power",
        "unknown field 'power'",
    ),
    # wrong types
    ("type-top-list", "cont", lambda d: "[]", "$", "expected an object, got a list"),
    ("type-top-string", "cont", lambda d: '"policy"', "$", "expected an object"),
    ("type-top-null", "cont", lambda d: "null", "$", "expected an object, got null"),
    ("type-name-number", "cont", setv("name", 5), "$.name", "expected a string"),
    ("type-description", "cont", setv("description", 5), "$.description", "expected a string"),
    (
        "type-inputs-object",
        "cont",
        setv("inputs", {}),
        "$.inputs",
        "expected a list, got an object",
    ),
    (
        "type-outputs-object",
        "cont",
        setv("outputs", {"force": 1}),
        "$.outputs",
        "expected a list, got an object",
    ),
    (
        "type-nodes-object",
        "cont",
        setv("nodes", {"0": {}}),
        "$.nodes",
        "expected a list, got an object",
    ),
    ("type-actions-string", "disc", setv("actions", "left"), "$.actions", "expected a list"),
    ("type-action-number", "disc", setv("actions", 1, 7), "$.actions[1]", "expected a string"),
    (
        "type-input-list",
        "cont",
        setv("inputs", 0, ["x"]),
        "$.inputs[0]",
        "expected an object, got a list",
    ),
    (
        "type-input-name",
        "cont",
        setv("inputs", 0, "name", None),
        "$.inputs[0].name",
        "expected a string",
    ),
    (
        "type-input-unit",
        "cont",
        setv("inputs", 0, "unit", 1),
        "$.inputs[0].unit",
        "expected a string",
    ),
    (
        "type-input-low-string",
        "cont",
        setv("inputs", 0, "low", "-1"),
        "$.inputs[0].low",
        "expected a number, got a string",
    ),
    (
        "type-input-high-bool",
        "cont",
        setv("inputs", 0, "high", True),
        "$.inputs[0].high",
        "expected a number, got a boolean",
    ),
    (
        "type-input-role",
        "cont",
        setv("inputs", 0, "role", 1),
        "$.inputs[0].role",
        "expected a string",
    ),
    (
        "type-input-description",
        "cont",
        setv("inputs", 2, "description", []),
        "$.inputs[2].description",
        "expected a string",
    ),
    (
        "type-output-string",
        "cont",
        setv("outputs", 0, "force"),
        "$.outputs[0]",
        "expected an object",
    ),
    (
        "type-transform-string",
        "cont",
        setv("outputs", 0, "transform", "clip"),
        "$.outputs[0].transform",
        "expected an object",
    ),
    (
        "type-transform-kind",
        "cont",
        setv(*TF0, "kind", None),
        "$.outputs[0].transform.kind",
        "expected a string",
    ),
    (
        "type-transform-low",
        "cont",
        setv(*TF1, "low", "0"),
        "$.outputs[1].transform.low",
        "expected a number",
    ),
    (
        "type-transform-high-null",
        "cont",
        setv(*TF1, "high", None),
        "$.outputs[1].transform.high",
        "expected a number, got null",
    ),
    (
        "type-node-list",
        "cont",
        setv("nodes", 1, [1]),
        "$.nodes[1]",
        "expected an object, got a list",
    ),
    (
        "type-node-null",
        "cont",
        setv("nodes", 1, None),
        "$.nodes[1]",
        "expected an object, got null",
    ),
    (
        "type-split-list",
        "cont",
        setv("nodes", 0, "split", [0, "<=", 0.5]),
        "$.nodes[0].split",
        "expected an object, got a list",
    ),
    (
        "type-leaf-list",
        "cont",
        setv("nodes", 1, "leaf", [0.1, -0.2]),
        "$.nodes[1].leaf",
        "expected an object, got a list",
    ),
    (
        "type-leaf-kind",
        "cont",
        setv("nodes", 1, "leaf", "kind", 0),
        "$.nodes[1].leaf.kind",
        "expected a string",
    ),
    (
        "type-threshold-string",
        "cont",
        setv(*SPLIT0, "threshold", "0.5"),
        "$.nodes[0].split.threshold",
        "expected a number, got a string",
    ),
    (
        "type-threshold-bool",
        "cont",
        setv(*SPLIT0, "threshold", False),
        "$.nodes[0].split.threshold",
        "expected a number, got a boolean",
    ),
    (
        "type-threshold-null",
        "cont",
        setv(*SPLIT0, "threshold", None),
        "$.nodes[0].split.threshold",
        "expected a number, got null",
    ),
    (
        "type-threshold-list",
        "cont",
        setv(*SPLIT0, "threshold", [0.5]),
        "$.nodes[0].split.threshold",
        "expected a number, got a list",
    ),
    (
        "type-feature-bool",
        "cont",
        setv(*SPLIT0, "feature", True),
        "$.nodes[0].split.feature",
        "expected an integer, got a boolean",
    ),
    (
        "type-feature-float",
        "cont",
        setv(*SPLIT0, "feature", 0.0),
        "$.nodes[0].split.feature",
        "expected an integer, got a number",
    ),
    (
        "type-feature-string",
        "cont",
        setv(*SPLIT0, "feature", "0"),
        "$.nodes[0].split.feature",
        "expected an integer, got a string",
    ),
    ("type-op-number", "cont", setv(*SPLIT0, "op", 1), "$.nodes[0].split.op", "expected a string"),
    (
        "type-true-float",
        "cont",
        setv("nodes", 0, "true", 1.0),
        "$.nodes[0].true",
        "expected an integer, got a number",
    ),
    (
        "type-false-bool",
        "cont",
        setv("nodes", 0, "false", True),
        "$.nodes[0].false",
        "expected an integer, got a boolean",
    ),
    (
        "type-false-string",
        "cont",
        setv("nodes", 0, "false", "2"),
        "$.nodes[0].false",
        "expected an integer, got a string",
    ),
    (
        "type-values-object",
        "cont",
        setv("nodes", 1, "leaf", "values", {"a": 1}),
        "$.nodes[1].leaf.values",
        "expected a list, got an object",
    ),
    (
        "type-value-string",
        "cont",
        setv("nodes", 1, "leaf", "values", 1, "x"),
        "$.nodes[1].leaf.values[1]",
        "expected a number, got a string",
    ),
    (
        "type-value-bool",
        "cont",
        setv("nodes", 1, "leaf", "values", 0, True),
        "$.nodes[1].leaf.values[0]",
        "expected a number, got a boolean",
    ),
    (
        "type-linear-outputs-object",
        "cont",
        setv(*LIN, "outputs", {}),
        "$.nodes[3].leaf.outputs",
        "expected a list, got an object",
    ),
    (
        "type-linear-output-number",
        "cont",
        setv(*LIN, "outputs", 1, 1.0),
        "$.nodes[3].leaf.outputs[1]",
        "expected an object, got a number",
    ),
    (
        "type-bias-string",
        "cont",
        setv(*LIN, "outputs", 1, "bias", "1"),
        "$.nodes[3].leaf.outputs[1].bias",
        "expected a number",
    ),
    (
        "type-terms-object",
        "cont",
        setv(*LIN, "outputs", 0, "terms", {"0": 1.0}),
        "$.nodes[3].leaf.outputs[0].terms",
        "expected a list, got an object",
    ),
    (
        "type-term-list",
        "cont",
        setv(*LIN, "outputs", 0, "terms", 0, [0, 1.0]),
        "$.nodes[3].leaf.outputs[0].terms[0]",
        "expected an object, got a list",
    ),
    (
        "type-term-feature-float",
        "cont",
        setv(*TERM0, "feature", 0.0),
        "$.nodes[3].leaf.outputs[0].terms[0].feature",
        "expected an integer, got a number",
    ),
    (
        "type-term-feature-bool",
        "cont",
        setv(*TERM0, "feature", False),
        "$.nodes[3].leaf.outputs[0].terms[0].feature",
        "expected an integer, got a boolean",
    ),
    (
        "type-coef-bool",
        "cont",
        setv(*TERM0, "coef", True),
        "$.nodes[3].leaf.outputs[0].terms[0].coef",
        "expected a number, got a boolean",
    ),
    (
        "type-probs-null",
        "disc",
        setv("nodes", 1, "leaf", "probs", None),
        "$.nodes[1].leaf.probs",
        "expected a list, got null",
    ),
    (
        "type-prob-string",
        "disc",
        setv("nodes", 1, "leaf", "probs", 2, "0.5"),
        "$.nodes[1].leaf.probs[2]",
        "expected a number, got a string",
    ),
    (
        "type-metadata-list",
        "cont",
        setv("metadata", ["a"]),
        "$.metadata",
        "expected an object, got a list",
    ),
    (
        "type-metadata-string",
        "cont",
        setv("metadata", "x"),
        "$.metadata",
        "expected an object, got a string",
    ),
    (
        "type-metadata-null",
        "cont",
        setv("metadata", None),
        "$.metadata",
        "expected an object, got null",
    ),
    # text-level numbers: NaN / infinity tokens, overflow
    (
        "nan-threshold",
        "cont",
        raw(*SPLIT0, "threshold", "NaN"),
        "$.nodes[0].split.threshold",
        "NaN",
    ),
    ("infinity-high", "cont", raw("inputs", 1, "high", "Infinity"), "$.inputs[1].high", "Infinity"),
    (
        "neg-infinity-low",
        "cont",
        raw("inputs", 1, "low", "-Infinity"),
        "$.inputs[1].low",
        "-Infinity",
    ),
    ("nan-metadata", "cont", raw("metadata", "source", "NaN"), "$.metadata.source", "NaN"),
    (
        "overflow-threshold",
        "cont",
        raw(*SPLIT0, "threshold", "1e400"),
        "$.nodes[0].split.threshold",
        "out of the float64 range",
    ),
    (
        "overflow-neg-coef",
        "cont",
        raw(*TERM0, "coef", "-1e400"),
        "$.nodes[3].leaf.outputs[0].terms[0].coef",
        "out of the float64 range",
    ),
    (
        "overflow-metadata",
        "cont",
        raw("metadata", "source", "1e999"),
        "$.metadata.source",
        "out of the float64 range",
    ),
    (
        "inexact-int-threshold",
        "cont",
        setv(*SPLIT0, "threshold", 2**53 + 1),
        "$.nodes[0].split.threshold",
        "not exactly representable",
    ),
    (
        "inexact-neg-int-bias",
        "cont",
        setv(*LIN, "outputs", 1, "bias", -(2**53 + 1)),
        "$.nodes[3].leaf.outputs[1].bias",
        "not exactly representable",
    ),
    (
        "overflow-int-threshold",
        "cont",
        setv(*SPLIT0, "threshold", 10**309),
        "$.nodes[0].split.threshold",
        "float64",
    ),
    (
        "overflow-int-2pow1024",
        "cont",
        setv("inputs", 0, "high", 2**1024),
        "$.inputs[0].high",
        "float64",
    ),
    (
        "int-literal-too-long",
        "cont",
        setv("metadata", "n", 10**500),
        "$.metadata.n",
        "more than 400 digits",
    ),
    # duplicate keys (text level)
    ("duplicate-key-top", "cont", text(_dup_key), "$", "duplicate key 'name'"),
    (
        "duplicate-key-split",
        "cont",
        text(_replace_once('"op": "<="', '"op": "<=", "op": "<"')),
        "$.nodes[0].split",
        "duplicate key 'op'",
    ),
    (
        "duplicate-key-metadata",
        "cont",
        text(_replace_once('"source": "test"', '"source": "test", "source": "x"')),
        "$.metadata",
        "duplicate key 'source'",
    ),
    # feature indices
    (
        "split-feature-high",
        "cont",
        setv(*SPLIT0, "feature", 3),
        "$.nodes[0].split.feature",
        "out of range",
    ),
    (
        "split-feature-negative",
        "cont",
        setv("nodes", 2, "split", "feature", -1),
        "$.nodes[2].split.feature",
        "out of range",
    ),
    (
        "term-feature-high",
        "cont",
        setv(*TERM0, "feature", 3),
        "$.nodes[3].leaf.outputs[0].terms[0].feature",
        "out of range",
    ),
    (
        "term-feature-negative",
        "cont",
        setv(*LIN, "outputs", 0, "terms", 1, "feature", -1),
        "$.nodes[3].leaf.outputs[0].terms[1].feature",
        "out of range",
    ),
    (
        "term-feature-repeated",
        "cont",
        setv(*LIN, "outputs", 0, "terms", 1, "feature", 0),
        "$.nodes[3].leaf.outputs[0].terms[1].feature",
        "appears twice",
    ),
    # children
    (
        "child-self",
        "cont",
        setv("nodes", 2, "true", 2),
        "$.nodes[2].true",
        "greater than its parent",
    ),
    (
        "child-before-parent",
        "cont",
        setv("nodes", 2, "false", 1),
        "$.nodes[2].false",
        "greater than its parent",
    ),
    (
        "child-negative",
        "cont",
        setv("nodes", 0, "true", -1),
        "$.nodes[0].true",
        "greater than its parent",
    ),
    (
        "child-out-of-range",
        "cont",
        setv("nodes", 2, "false", 5),
        "$.nodes[2].false",
        "less than the node count",
    ),
    (
        "child-twice",
        "cont",
        setv("nodes", 0, "false", 3),
        "$.nodes[2].true",
        "node 3 is already a child of node 0",
    ),
    (
        "child-true-equals-false",
        "cont",
        setv("nodes", 2, "false", 3),
        "$.nodes[2].false",
        "already a child of node 2",
    ),
    (
        "node-unreferenced",
        "cont",
        edit(lambda d: d["nodes"].append({"leaf": {"kind": "constant", "values": [0, 0]}})),
        "$.nodes[5]",
        "not referenced",
    ),
    ("nodes-empty", "cont", setv("nodes", []), "$.nodes", "at least one node"),
    # leaves vs policy kind
    (
        "prob-negative",
        "disc",
        setv("nodes", 1, "leaf", "probs", [-0.1, 0.6, 0.5]),
        "$.nodes[1].leaf.probs[0]",
        ">= 0",
    ),
    (
        "probs-sum-high",
        "disc",
        setv("nodes", 1, "leaf", "probs", [0.2, 0.3, 0.5 + 2e-9]),
        "$.nodes[1].leaf.probs",
        "sum to 1",
    ),
    (
        "probs-sum-low",
        "disc",
        setv("nodes", 2, "leaf", "probs", [0.5, 0.25, 0.25 - 2e-9]),
        "$.nodes[2].leaf.probs",
        "sum to 1",
    ),
    (
        "probs-too-short",
        "disc",
        setv("nodes", 1, "leaf", "probs", [0.5, 0.5]),
        "$.nodes[1].leaf.probs",
        "expected 3 probs",
    ),
    (
        "probs-too-long",
        "disc",
        setv("nodes", 2, "leaf", "probs", [1, 0, 0, 0]),
        "$.nodes[2].leaf.probs",
        "expected 3 probs",
    ),
    (
        "categorical-in-continuous",
        "cont",
        setv("nodes", 1, "leaf", {"kind": "categorical", "probs": [1.0]}),
        "$.nodes[1].leaf",
        "categorical leaf in a continuous policy",
    ),
    (
        "constant-in-discrete",
        "disc",
        setv("nodes", 2, "leaf", {"kind": "constant", "values": []}),
        "$.nodes[2].leaf.kind",
        "needs categorical leaves",
    ),
    (
        "linear-in-discrete",
        "disc",
        setv("nodes", 1, "leaf", {"kind": "linear", "outputs": []}),
        "$.nodes[1].leaf.kind",
        "needs categorical leaves",
    ),
    (
        "discrete-with-outputs",
        "disc",
        setv("outputs", [{"name": "y"}]),
        "$.outputs",
        "must have outputs []",
    ),
    (
        "continuous-no-outputs",
        "cont",
        setv("outputs", []),
        "$.outputs",
        "needs at least one output",
    ),
    (
        "discrete-actions-missing",
        "disc",
        delete("actions"),
        "$.outputs",
        "needs at least one output",
    ),
    ("actions-empty", "disc", setv("actions", []), "$.actions", "non-empty list"),
    (
        "constant-values-short",
        "cont",
        setv("nodes", 1, "leaf", "values", [0.1]),
        "$.nodes[1].leaf.values",
        "expected 2 values",
    ),
    (
        "constant-values-long",
        "cont",
        setv("nodes", 4, "leaf", "values", [1, 2, 3]),
        "$.nodes[4].leaf.values",
        "expected 2 values",
    ),
    (
        "linear-outputs-short",
        "cont",
        edit(lambda d: d["nodes"][3]["leaf"]["outputs"].pop()),
        "$.nodes[3].leaf.outputs",
        "expected 2 outputs",
    ),
    (
        "unknown-leaf-kind",
        "cont",
        setv("nodes", 1, "leaf", "kind", "table"),
        "$.nodes[1].leaf.kind",
        "unknown leaf kind 'table'",
    ),
    # names
    ("name-empty", "cont", setv("name", ""), "$.name", "must not be empty"),
    ("name-whitespace", "cont", setv("name", " \t\n"), "$.name", "must not be empty"),
    (
        "name-leading-space",
        "cont",
        setv("inputs", 0, "name", " x"),
        "$.inputs[0].name",
        "whitespace",
    ),
    ("name-trailing-newline", "disc", setv("actions", 0, "a\n"), "$.actions[0]", "whitespace"),
    (
        "input-name-empty",
        "cont",
        setv("inputs", 1, "name", ""),
        "$.inputs[1].name",
        "must not be empty",
    ),
    (
        "input-name-whitespace",
        "cont",
        setv("inputs", 0, "name", "   "),
        "$.inputs[0].name",
        "must not be empty",
    ),
    (
        "output-name-empty",
        "cont",
        setv("outputs", 1, "name", ""),
        "$.outputs[1].name",
        "must not be empty",
    ),
    (
        "output-name-whitespace",
        "cont",
        setv("outputs", 0, "name", "\u3000"),
        "$.outputs[0].name",
        "must not be empty",
    ),
    ("action-name-empty", "disc", setv("actions", 0, ""), "$.actions[0]", "must not be empty"),
    (
        "action-name-whitespace",
        "disc",
        setv("actions", 2, " "),
        "$.actions[2]",
        "must not be empty",
    ),
    (
        "input-name-duplicate",
        "cont",
        setv("inputs", 2, "name", "x"),
        "$.inputs[2].name",
        "duplicate input name 'x'",
    ),
    (
        "output-name-duplicate",
        "cont",
        setv("outputs", 1, "name", "force"),
        "$.outputs[1].name",
        "duplicate output name 'force'",
    ),
    (
        "action-name-duplicate",
        "disc",
        setv("actions", 2, "left"),
        "$.actions[2]",
        "duplicate action name 'left'",
    ),
    (
        "output-named-like-input",
        "cont",
        setv("outputs", 1, "name", "v"),
        "$.outputs[1].name",
        "also an input name",
    ),
    # domains and transforms
    (
        "input-low-above-high",
        "cont",
        setv("inputs", 0, "low", 1.5),
        "$.inputs[0].low",
        "empty domain",
    ),
    (
        "clip-low-above-high",
        "cont",
        setv(*TF1, "low", 2.0),
        "$.outputs[1].transform.low",
        "clip needs low <= high",
    ),
    (
        "tanh-span-overflows",
        "cont",
        lambda d: (d["outputs"][0]["transform"].update(low=-1e308, high=1e308), d)[1],
        "$.outputs[0].transform.high",
        "overflows",
    ),
    (
        "tanh-low-equals-high",
        "cont",
        setv(*TF0, "low", 3.0),
        "$.outputs[0].transform.low",
        "tanh_affine needs low < high",
    ),
    (
        "tanh-low-above-high",
        "cont",
        setv(*TF0, "high", -4),
        "$.outputs[0].transform.low",
        "tanh_affine needs low < high",
    ),
    (
        "identity-with-low-high",
        "cont",
        setv(*TF0, "kind", "identity"),
        "$.outputs[0].transform.low",
        "unknown field 'low'",
    ),
    (
        "identity-with-high",
        "cont",
        setv("outputs", 0, "transform", {"kind": "identity", "high": 1.0}),
        "$.outputs[0].transform.high",
        "unknown field 'high'",
    ),
    (
        "transform-kind-unknown",
        "cont",
        setv(*TF1, "kind", "sigmoid"),
        "$.outputs[1].transform.kind",
        "unknown transform kind 'sigmoid'",
    ),
    ("op-reversed", "cont", setv(*SPLIT0, "op", "=>"), "$.nodes[0].split.op", "op must be one of"),
    (
        "op-ge",
        "cont",
        setv("nodes", 2, "split", "op", ">="),
        "$.nodes[2].split.op",
        "op must be one of",
    ),
    ("op-eq", "cont", setv(*SPLIT0, "op", "=="), "$.nodes[0].split.op", "op must be one of"),
    (
        "role-unknown",
        "cont",
        setv("inputs", 2, "role", "action"),
        "$.inputs[2].role",
        "role must be one of",
    ),
    # text level: syntax, encoding
    ("json-syntax", "cont", text(_bad_syntax), None, "line 3 column"),
    ("json-truncated", "cont", text(lambda s: s[: len(s) // 2]), None, "invalid JSON"),
    ("json-empty", "cont", text(lambda s: ""), None, "invalid JSON"),
    ("json-trailing-garbage", "cont", text(lambda s: s + " x"), None, "Extra data"),
    (
        "not-utf8",
        "cont",
        text(lambda s: s.encode().replace(b'"cont"', b'"c\xffnt"')),
        None,
        "not UTF-8",
    ),
    (
        "not-utf8-truncated-sequence",
        "cont",
        text(lambda s: s.encode() + b"\xc3"),
        None,
        "not UTF-8",
    ),
    (
        "not-utf8-encoded-surrogate",
        "cont",
        text(lambda s: s.encode().replace(b'"cont"', b'"\xed\xa0\x80"')),
        None,
        "not UTF-8",
    ),
]


@pytest.mark.parametrize(
    ("base", "mutation", "path", "fragment"),
    [pytest.param(b, m, p, f, id=i) for i, b, m, p, f in CASES],
)
def test_invalid_document_is_rejected(
    base: str, mutation: Mutation, path: str | None, fragment: str
) -> None:
    """Each rule: IRError with the JSON path of the offending value and a clear message."""
    doc = mutation(BASES[base]())
    source = doc if isinstance(doc, str | bytes) else json.dumps(doc)
    with pytest.raises(IRError) as info:
        loads(source)
    err = info.value
    assert err.path == path, str(err)
    assert fragment in str(err)
    assert err.reason in str(err)


def test_case_ids_are_unique() -> None:
    """The table has no accidental duplicate rows."""
    ids = [c[0] for c in CASES]
    assert len(ids) == len(set(ids))


@pytest.mark.parametrize("name", sorted(BASES))
def test_bases_are_valid(name: str) -> None:
    """The unmutated bases load (so every rejection above is due to its mutation)."""
    p = loads(json.dumps(BASES[name]()))
    assert isinstance(p, Policy)
    _assert_round_trip(p)


def test_load_missing_file_names_the_file(tmp_path: Path) -> None:
    """A missing file is an IRError that names the file."""
    missing = tmp_path / "no_such_policy.json"
    with pytest.raises(IRError) as info:
        load(missing)
    assert "no_such_policy.json" in str(info.value)


def test_load_directory_is_irerror(tmp_path: Path) -> None:
    """A directory is not a policy file."""
    with pytest.raises(IRError) as info:
        load(tmp_path)
    assert str(tmp_path) in str(info.value)


def test_load_invalid_file_keeps_path(tmp_path: Path) -> None:
    """``load`` names the file and still reports the JSON path of the bad value."""
    doc = continuous_base()
    doc["name"] = ""
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(IRError) as info:
        load(f)
    assert "bad.json" in str(info.value)
    assert "must not be empty" in str(info.value)
    assert info.value.path == "$.name"


def test_load_valid_file(tmp_path: Path) -> None:
    """``load`` of a file equals ``loads`` of its text."""
    s = json.dumps(continuous_base())
    f = tmp_path / "ok.json"
    f.write_text(s, encoding="utf-8")
    assert load(f) == loads(s)


# --- valid edge cases --------------------------------------------------------------------


def _assert_round_trip(p: Policy) -> None:
    s = dumps(p)
    q = loads(s)
    assert q == p
    assert dumps(q) == s
    assert loads(s.encode("utf-8")) == p
    assert len(digest(p)) == 64


def _bits(x: float) -> bytes:
    return struct.pack("<d", x)


def _zero_inputs(d: Doc) -> None:
    d["inputs"] = []
    d["nodes"] = [{"leaf": {"kind": "constant", "values": [0.5, -1]}}]


def _zero_inputs_discrete(d: Doc) -> None:
    d["inputs"] = []
    d["nodes"] = [{"leaf": {"kind": "categorical", "probs": [0, 1, 0]}}]


def _ints_for_floats(d: Doc) -> None:
    d["inputs"][0].update(low=-1, high=1)
    d["outputs"][0]["transform"].update(low=-3, high=3)
    d["nodes"][0]["split"]["threshold"] = 0
    d["nodes"][3]["leaf"]["outputs"][1]["bias"] = 2**53
    d["nodes"][3]["leaf"]["outputs"][0]["terms"][0]["coef"] = -(2**60)


def _optional_fields_absent(d: Doc) -> None:
    del d["description"], d["actions"], d["metadata"]
    d["inputs"] = [{"name": n} for n in ("x", "v", "e")]
    d["outputs"][0] = {"name": "force"}
    d["outputs"][1]["transform"] = None


def _weird_names(d: Doc) -> None:
    d["name"] = 'a "quoted" */ name /* with\nnewline\\ and\ttab'
    d["description"] = '*/ end of comment; """ triple; \r\n and \x00 nul'
    d["inputs"][0]["name"] = "角度 θ"
    d["inputs"][1]["name"] = "v\n*/"
    d["inputs"][2]["name"] = "🚀 e\u0301"  # e + combining acute
    d["outputs"][0]["name"] = "force'); DROP"
    d["outputs"][1]["name"] = "</script>"


def _nested_metadata(d: Doc) -> None:
    d["metadata"] = {
        "a": {"b": [1, {"c": None, "d": True, "e": [[], {}]}], "f": 1.5},
        "": "empty key",
        "big": 10**300,
        "neg": -0.0,
        "list": [1, "x", False],
    }


def _single_action(d: Doc) -> None:
    d["actions"] = ["only"]
    d["nodes"][1]["leaf"]["probs"] = [1.0]
    d["nodes"][2]["leaf"]["probs"] = [1]


def _one_bare_input(d: Doc) -> None:
    d["inputs"] = [{"name": "b"}]
    d["nodes"][0]["split"]["feature"] = 0


VALID: list[tuple[str, str, Callable[[Doc], None]]] = [
    ("zero-inputs-single-leaf", "cont", _zero_inputs),
    ("zero-inputs-discrete", "disc", _zero_inputs_discrete),
    ("ints-for-floats", "cont", _ints_for_floats),
    ("optional-fields-absent", "cont", _optional_fields_absent),
    ("negative-zero", "cont", lambda d: d["nodes"][0]["split"].update(threshold=-0.0)),
    ("subnormal-threshold", "cont", lambda d: d["nodes"][2]["split"].update(threshold=5e-324)),
    (
        "subnormal-negative",
        "cont",
        lambda d: d["nodes"][0]["split"].update(threshold=-2.2250738585072009e-308),
    ),
    ("huge-threshold", "cont", lambda d: d["nodes"][0]["split"].update(threshold=1.7e308)),
    ("exact-big-int-threshold", "cont", lambda d: d["nodes"][0]["split"].update(threshold=2**1023)),
    ("weird-names", "cont", _weird_names),
    ("nested-metadata", "cont", _nested_metadata),
    ("point-domain", "cont", lambda d: d["inputs"][0].update(low=0.25, high=0.25)),
    (
        "clip-low-equals-high",
        "cont",
        lambda d: d["outputs"][1]["transform"].update(low=0.5, high=0.5),
    ),
    ("identity-explicit", "cont", lambda d: d["outputs"][1].update(transform={"kind": "identity"})),
    (
        "probs-within-tolerance",
        "disc",
        lambda d: d["nodes"][1]["leaf"].update(probs=[0.2, 0.3, 0.5 + 5e-10]),
    ),
    ("single-action", "disc", _single_action),
    ("one-bare-input", "disc", _one_bare_input),
    ("unicode-action-names", "disc", lambda d: d.update(actions=["左", "st\nay", '"r"'])),
    ("empty-description", "cont", lambda d: d.update(description="")),
]


@pytest.mark.parametrize(("base", "change"), [pytest.param(b, c, id=i) for i, b, c in VALID])
def test_valid_edge_case_is_accepted(base: str, change: Callable[[Doc], None]) -> None:
    """Valid edge cases load and round-trip bit-exactly."""
    doc = BASES[base]()
    change(doc)
    p = loads(json.dumps(doc, ensure_ascii=False))
    assert loads(json.dumps(doc)) == p  # \u escapes read the same
    _assert_round_trip(p)


def test_negative_zero_and_subnormals_are_bit_exact() -> None:
    """-0.0 and subnormal numbers survive dumps/loads with every bit intact."""
    doc = continuous_base()
    doc["nodes"][0]["split"]["threshold"] = -0.0
    doc["nodes"][2]["split"]["threshold"] = 5e-324
    doc["nodes"][1]["leaf"]["values"] = [-0.0, 2.2250738585072009e-308]
    p = loads(json.dumps(doc))
    q = loads(dumps(p))
    for r in (p, q):
        assert _bits(r.nodes[0].threshold) == _bits(-0.0)
        assert _bits(r.nodes[2].threshold) == _bits(5e-324)
        assert [_bits(v) for v in r.nodes[1].values] == [
            _bits(-0.0),
            _bits(2.2250738585072009e-308),
        ]
    assert '"threshold": -0.0' in dumps(p)
    assert math.copysign(1.0, q.nodes[1].values[0]) == -1.0


def test_weird_names_survive() -> None:
    """Names with quotes, newlines, ``*/`` and non-ASCII read back unchanged."""
    doc = continuous_base()
    _weird_names(doc)
    p = loads(dumps(loads(json.dumps(doc))))
    assert p.name == doc["name"]
    assert p.input_names == ("角度 θ", "v\n*/", "🚀 e\u0301")
    assert p.output_names == ("force'); DROP", "</script>")


def test_metadata_kept_verbatim() -> None:
    """Nested metadata is kept as plain JSON and written back unchanged."""
    doc = continuous_base()
    _nested_metadata(doc)
    p = loads(json.dumps(doc))
    assert json.loads(dumps(p))["metadata"] == doc["metadata"]


def test_bytes_and_str_agree() -> None:
    """UTF-8 bytes and str input give the same policy."""
    s = json.dumps(continuous_base(), ensure_ascii=False)
    assert loads(s.encode("utf-8")) == loads(s)


def test_lone_surrogate_name_cannot_make_an_unwritable_policy() -> None:
    """A ``\\ud800`` escape in a name is either rejected, or the policy can still be
    written as UTF-8 (``dump``/``digest``) and round-trips."""
    doc = continuous_base()
    doc["name"] = "bad\ud800name"
    try:
        p = loads(json.dumps(doc))  # ensure_ascii: the text holds the escape "\ud800"
    except IRError:
        return
    s = dumps(p)
    s.encode("utf-8")
    digest(p)
    assert loads(s) == p


@pytest.mark.parametrize(
    "example",
    sorted((Path(__file__).resolve().parents[2] / "examples").glob("*.json")),
    ids=lambda p: p.name,
)
def test_examples_round_trip(example: Path) -> None:
    """The shipped examples load and round-trip."""
    p = load(example)
    _assert_round_trip(p)
    assert loads(example.read_text(encoding="utf-8")) == p


@pytest.mark.parametrize("depth", [50, 300, 600, 900, 5000, 100_000])
@pytest.mark.parametrize("bracket", ["[]", "{}"])
def test_deeply_nested_metadata(depth: int, bracket: str) -> None:
    """Deep nesting is either accepted (and round-trips) or an IRError, never a
    RecursionError."""
    inner = "0" if bracket == "[]" else '{"k": 0}'
    opener = "[" if bracket == "[]" else '{"k": '
    closer = "]" if bracket == "[]" else "}"
    s = json.dumps(continuous_base()).replace(
        '"source": "test"', f'"deep": {opener * depth}{inner}{closer * depth}'
    )
    try:
        p = loads(s)
    except IRError as err:
        assert err.path is None or err.path.startswith("$.metadata")
        return
    _assert_round_trip(p)
