"""JSON round trips are bit-exact for every generated policy, names and numbers included."""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from icct.ir import (
    ConstantLeaf,
    Input,
    LinearLeaf,
    LinearOutput,
    Output,
    Policy,
    Split,
    Term,
    digest,
    dump,
    dumps,
    load,
    loads,
)
from tests.support.strategies import policies

FLOATS = st.floats(allow_nan=False, allow_infinity=False)
NAMES = st.text(st.characters(exclude_categories=("Cs",)), min_size=1, max_size=12).filter(
    lambda s: s.strip() == s != ""
)
JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**60), 2**60) | FLOATS | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=10,
)


def _bits(policy: Policy) -> list[bytes]:
    """Every float of a policy as its 8 bytes, in a fixed order."""
    out = []
    for node in policy.nodes:
        if isinstance(node, Split):
            out.append(struct.pack("<d", node.threshold))
        elif isinstance(node, ConstantLeaf):
            out += [struct.pack("<d", v) for v in node.values]
        elif isinstance(node, LinearLeaf):
            for o in node.outputs:
                out.append(struct.pack("<d", o.bias))
                out += [struct.pack("<d", t.coef) for t in o.terms]
        else:
            out += [struct.pack("<d", p) for p in node.probs]
    for inp in policy.inputs:
        out += [b"none" if v is None else struct.pack("<d", v) for v in (inp.low, inp.high)]
    return out


@settings(max_examples=200, deadline=None)
@given(policies())
def test_generated_policies_round_trip(policy: Policy) -> None:
    text = dumps(policy)
    back = loads(text)
    assert back == policy
    assert dumps(back) == text
    assert _bits(back) == _bits(policy)
    assert digest(back) == digest(policy)


@st.composite
def odd_policies(draw: st.DrawFn) -> Policy:
    """Arbitrary names, units, extreme floats (subnormal, -0.0, huge) and metadata."""
    names = draw(st.lists(NAMES, min_size=3, max_size=3, unique=True))
    t, bias, coef, value = (draw(FLOATS) for _ in range(4))
    low = draw(st.none() | FLOATS)
    return Policy(
        name=draw(NAMES),
        description=draw(st.none() | st.text(max_size=20)),
        inputs=[
            Input(names[0], draw(st.text(max_size=5)), low, None),
            Input(names[1], description=draw(st.text(max_size=5))),
        ],
        outputs=[Output(names[2], draw(st.text(max_size=5)))],
        nodes=[
            Split(0, draw(st.sampled_from(["<=", "<"])), t, 1, 2),
            LinearLeaf([LinearOutput(bias, [Term(1, coef)])]),
            ConstantLeaf([value]),
        ],
        metadata=draw(st.dictionaries(st.text(max_size=6), JSON_VALUES, max_size=4)),
    )


@settings(max_examples=200, deadline=None)
@given(odd_policies())
def test_extreme_numbers_and_names_round_trip(policy: Policy) -> None:
    text = dumps(policy)
    back = loads(text)
    assert back == policy and dumps(back) == text and _bits(back) == _bits(policy)
    assert loads(text.encode("utf-8")) == policy


def test_canonical_text_is_one_node_per_line_and_json() -> None:
    p = Policy(
        "p",
        [Input("x", low=-1.0)],
        [Output("y")],
        [Split(0, "<", -0.0, 1, 2), ConstantLeaf([5e-324]), ConstantLeaf([1e308])],
    )
    text = dumps(p)
    lines = text.splitlines()
    assert (
        '    {"split": {"feature": 0, "op": "<", "threshold": -0.0}, "true": 1, "false": 2},'
        in lines
    )
    assert '"high": null' in text and "Infinity" not in text and text.endswith("}\n")
    assert json.loads(text)["nodes"][1]["leaf"]["values"] == [5e-324]


def test_examples_are_canonical() -> None:
    for path in sorted((Path(__file__).resolve().parents[2] / "examples").glob("*.json")):
        assert dumps(load(path)) == path.read_text(encoding="utf-8"), path


def test_dump_writes_atomically(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A write that fails before it completes leaves the old file as it was and no
    temporary file behind; a write in place (open the target, write) would not."""
    old = Policy("old", [Input("x")], [Output("y")], [ConstantLeaf([1.0])])
    new = Policy("new", [Input("x")], [Output("y")], [ConstantLeaf([2.0])])
    target = tmp_path / "p.json"
    dump(old, target)
    before = target.read_bytes()

    def fail(*args: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError):
        dump(new, target)
    assert target.read_bytes() == before
    assert [f.name for f in tmp_path.iterdir()] == ["p.json"]
    monkeypatch.undo()
    dump(new, target)
    assert load(target) == new and [f.name for f in tmp_path.iterdir()] == ["p.json"]


def test_negative_zero_written_as_an_integer_keeps_its_sign() -> None:
    text = dumps(Policy("p", [Input("x")], [Output("y")], [ConstantLeaf([1.0])]))
    back = loads(text.replace('"values": [1.0]', '"values": [-0]'))
    assert str(back.nodes[0].values[0]) == "-0.0"
