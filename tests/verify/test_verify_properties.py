"""Property files (verify.properties): valid files load field by field; every kind of bad
file gives a PropertyError naming the problem (and the property); random files with random
mutations never give anything else."""

from __future__ import annotations

import json
import math
import re
from fractions import Fraction
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from icct.ir import CategoricalLeaf, ConstantLeaf, Input, Output, Policy
from verify import PropertyError, PropertySet, load_properties, loads_properties, parse
from verify.expressions import And, Compare, Const, Linear

POLICY = Policy(
    "p",
    [
        Input("speed", "m/s", 0.0, 40.0),
        Input("gap", "m", 0.0, 100.0),
        Input("lane offset", "m", -2.0, 2.0),
    ],
    [Output("accel")],
    [ConstantLeaf([0.0])],
)
DISC = Policy(
    "d",
    [Input("speed", "m/s", 0.0, 40.0)],
    [],
    [CategoricalLeaf([1.0, 0.0])],
    actions=["brake", "keep"],
)

VALID = """
# a comment
[domain]
speed = [0.0, 30.0]
gap = [-inf, 50]
"lane offset" = [-1.5, inf]

[[property]]
name = "gentle when close"
assume = "gap <= 5 and speed >= 0"
guarantee = "accel <= 1.5"
timeout = 10
description = "decelerate gently"

[[property]]
name = "bounded"
guarantee = "-3 <= accel <= 3"
"""


def loads(text: str, policy: Policy = POLICY) -> PropertySet:
    return loads_properties(policy, text)


def error(text: str, policy: Policy = POLICY) -> str:
    with pytest.raises(PropertyError) as info:
        loads_properties(policy, text)
    return str(info.value)


def prop(body: str, name: str = "p1") -> str:
    return f'[[property]]\nname = "{name}"\n{body}\n'


# ---------------------------------------------------------------------------- valid


def test_a_valid_file_loads_field_by_field() -> None:
    ps = loads(VALID)
    assert ps.source is None
    assert ps.domain == {"speed": (0.0, 30.0), "gap": (None, 50.0), "lane offset": (-1.5, None)}
    assert all(isinstance(v, float) for b in ps.domain.values() for v in b if v is not None)
    first, second = ps.properties
    assert first.name == "gentle when close"
    assert first.assume_text == "gap <= 5 and speed >= 0"
    assert first.guarantee_text == "accel <= 1.5"
    assert first.assume == And(
        (
            Compare(Linear(((("x", 1), Fraction(1)),), Fraction(-5)), "<="),
            Compare(Linear(((("x", 0), Fraction(-1)),), Fraction(0)), "<="),
        )
    )
    assert first.guarantee == Compare(Linear(((("y", 0), Fraction(1)),), Fraction(-3, 2)), "<=")
    assert first.timeout == 10.0 and isinstance(first.timeout, float)
    assert first.description == "decelerate gently"
    assert second.name == "bounded"
    assert second.assume == Const(True)
    assert second.guarantee == parse(POLICY, "-3 <= accel <= 3")
    assert second.timeout == 30.0  # the documented default
    assert second.description is None


def test_domain_edge_cases() -> None:
    ps = loads("[domain]\nspeed = [1.5, 1.5]\ngap = [-0.0, 0]\n" + prop('guarantee = "accel <= 1"'))
    assert ps.domain == {"speed": (1.5, 1.5), "gap": (-0.0, 0.0)}
    assert loads(prop('guarantee = "accel <= 1"')).domain == {}
    (p,) = loads(prop('guarantee = "accel <= 1"\ntimeout = 0.25')).properties
    assert p.timeout == 0.25


def test_load_from_a_path_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "props.toml"
    path.write_text(VALID, encoding="utf-8")
    ps = load_properties(POLICY, path)
    assert ps.source == str(path)
    assert [p.name for p in ps.properties] == ["gentle when close", "bounded"]
    assert load_properties(POLICY, str(path)) == ps
    bad = tmp_path / "bad.toml"
    bad.write_text(prop('guarantee = "acel <= 1"'), encoding="utf-8")
    with pytest.raises(PropertyError) as info:
        load_properties(POLICY, bad)
    message = str(info.value)
    assert str(bad) in message and "'p1'" in message and "acel" in message


def test_unicode_names_and_discrete_guarantees() -> None:
    text = (
        '[[property]]\nname = "bremst früh ✓"\nassume = "speed >= 20"\n'
        'guarantee = \'action == "brake" or prob("keep") <= 0.1\'\n'
    )
    (p,) = loads(text, DISC).properties
    assert p.name == "bremst früh ✓"
    assert p.guarantee == parse(DISC, 'action == "brake" or prob("keep") <= 0.1')


# ---------------------------------------------------------------------------- invalid

BAD = [
    # (text, words that must all appear in the message)
    ("[[property]\nname = 'x'", ["not valid TOML"]),
    ('name = "x"\nguarantee = "accel <= 1"', ["unknown top-level key"]),
    ("foo = 1\n" + prop('guarantee = "accel <= 1"'), ["foo"]),
    ('[properties]\nname = "x"\nguarantee = "accel <= 1"', ["properties"]),
    ("property = 1", ["property", "[[property]]"]),
    ('property = "accel <= 1"', ["[[property]]"]),
    ('[property]\nname = "x"\nguarantee = "accel <= 1"', ["[[property]]"]),
    ("", ["no [[property]]"]),
    ("[domain]\nspeed = [0.0, 1.0]\n", ["no [[property]]"]),
    # unknown keys: named, with the property's position
    (prop('guarantee = "accel <= 1"\ngaurantee = "accel <= 2"'), ["gaurantee", "property 1"]),
    (
        prop('guarantee = "accel <= 1"')
        + prop('guarantee = "accel <= 1"\nassumes = "speed >= 1"', "p2"),
        ["assumes", "property 2"],
    ),
    (prop('guarantee = "accel <= 1"\n[property.sub]\nx = 1'), ["sub"]),
    # names
    (prop('assume = "speed >= 1"'), ["'p1'", "guarantee"]),
    (prop('guarantee = "accel <= 1"') + prop('guarantee = "accel <= 2"', "p1"), ["'p1'", "twice"]),
    ('[[property]]\nname = ""\nguarantee = "accel <= 1"', ["name"]),
    ('[[property]]\nname = "   "\nguarantee = "accel <= 1"', ["name"]),
    ('[[property]]\nname = 3\nguarantee = "accel <= 1"', ["name"]),
    ('[[property]]\nguarantee = "accel <= 1"', ["name"]),
    # [domain]
    ("[domain]\nsped = [0.0, 1.0]\n" + prop('guarantee = "accel <= 1"'), ["'sped'", "speed"]),
    ("[domain]\naccel = [0.0, 1.0]\n" + prop('guarantee = "accel <= 1"'), ["'accel'"]),
    ("[domain]\nspeed = [1.0]\n" + prop('guarantee = "accel <= 1"'), ["speed", "[low, high]"]),
    ("[domain]\nspeed = [0.0, 1.0, 2.0]\n" + prop('guarantee = "accel <= 1"'), ["speed"]),
    ("[domain]\nspeed = 1.0\n" + prop('guarantee = "accel <= 1"'), ["speed"]),
    ('[domain]\nspeed = "0:1"\n' + prop('guarantee = "accel <= 1"'), ["speed"]),
    ("[domain]\nspeed = [true, 1]\n" + prop('guarantee = "accel <= 1"'), ["speed"]),
    ('[domain]\nspeed = ["0", "1"]\n' + prop('guarantee = "accel <= 1"'), ["speed"]),
    ("[domain]\nspeed = {low = 0, high = 1}\n" + prop('guarantee = "accel <= 1"'), ["speed"]),
    ("[domain]\nspeed = [2.0, 1.0]\n" + prop('guarantee = "accel <= 1"'), ["speed", "low"]),
    ("[domain]\nspeed = [nan, 1.0]\n" + prop('guarantee = "accel <= 1"'), ["speed"]),
    ("[domain]\nspeed = [0.0, nan]\n" + prop('guarantee = "accel <= 1"'), ["speed"]),
    ("[domain]\nspeed = [inf, inf]\n" + prop('guarantee = "accel <= 1"'), ["speed"]),
    ("[domain]\nspeed = [-inf, -inf]\n" + prop('guarantee = "accel <= 1"'), ["speed"]),
    ("domain = 3\n" + prop('guarantee = "accel <= 1"'), ["[domain]"]),
    ("domain = [1, 2]\n" + prop('guarantee = "accel <= 1"'), ["[domain]"]),
    # non-string expressions
    (prop("guarantee = 1"), ["'p1'", "guarantee", "string"]),
    (prop("guarantee = true"), ["'p1'", "guarantee", "string"]),
    (prop('guarantee = ["accel <= 1"]'), ["'p1'", "guarantee", "string"]),
    (prop('assume = true\nguarantee = "accel <= 1"'), ["'p1'", "assume", "string"]),
    (prop('guarantee = "accel <= 1"\ndescription = 3'), ["'p1'", "description", "string"]),
    # timeouts
    *[
        (prop(f'guarantee = "accel <= 1"\ntimeout = {t}'), ["'p1'", "timeout"])
        for t in ("0", "-1", "0.0", '"10"', "true", "inf", "nan", "[]", "-inf")
    ],
    # expressions: the property, which expression, the column
    (prop('guarantee = "acel <= 1"'), ["'p1'", "guarantee", "'acel'", "'accel'", "column 1"]),
    (
        prop('assume = "speed >= 1 and accel <= 2"\nguarantee = "accel <= 1"'),
        ["'p1'", "assume", "accel", "column 16"],
    ),
    (prop('guarantee = "accel * speed <= 1"'), ["'p1'", "non-linear", "column"]),
    (prop('guarantee = "__import__(\\"os\\")"'), ["'p1'", "__import__"]),
    (prop('guarantee = ""'), ["'p1'", "empty"]),
    (prop('guarantee = "action == \\"brake\\""'), ["'p1'", "action"]),
]


@pytest.mark.parametrize(("text", "words"), BAD, ids=[repr(b[0])[:50] for b in BAD])
def test_bad_files_name_the_problem(text: str, words: list[str]) -> None:
    message = error(text)
    for word in words:
        assert word in message, message


def test_discrete_assumptions_may_not_mention_the_action() -> None:
    message = error(prop('assume = "action == \\"brake\\""\nguarantee = "speed >= 0"'), DISC)
    assert "'p1'" in message and "assume" in message and "action" in message
    message = error(prop('guarantee = "action == \\"brk\\""'), DISC)
    assert "'brk'" in message and "'brake'" in message


def test_not_utf8_and_unreadable_files(tmp_path: Path) -> None:
    path = tmp_path / "latin1.toml"
    path.write_bytes(prop('description = "café"\nguarantee = "accel <= 1"').encode("latin-1"))
    with pytest.raises(PropertyError, match="UTF-8") as info:
        load_properties(POLICY, path)
    assert str(path) in str(info.value)
    path.write_bytes(b"\xff\xfe" + prop('guarantee = "accel <= 1"').encode("utf-16-le"))
    with pytest.raises(PropertyError, match="UTF-8"):
        load_properties(POLICY, path)
    with pytest.raises(PropertyError, match="cannot read"):
        load_properties(POLICY, tmp_path / "missing.toml")
    with pytest.raises(PropertyError):
        load_properties(POLICY, tmp_path)  # a directory


# ---------------------------------------------------------------------------- random files

NAMES = st.text(min_size=1, max_size=12).filter(lambda s: s.strip())
ASSUMES = [
    "true",
    "speed >= 1",
    "0 <= gap <= 5 and `lane offset` < 0",
    "speed + 2 * gap <= 30 or not speed > 3",
]
GUARANTEES = ["accel <= 1.5", "-3 <= accel <= 3", "accel - speed >= 0 or gap > 5", "not accel == 0"]
INPUTS = ["speed", "gap", "lane offset"]


def toml_str(s: str) -> str:
    """A TOML basic string (JSON escapes, plus DEL, which TOML wants escaped too)."""
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def toml_value(v: Any) -> str:
    if isinstance(v, str):
        return toml_str(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return (
            "nan"
            if math.isnan(v)
            else "inf"
            if v == math.inf
            else "-inf"
            if v == -math.inf
            else repr(v)
        )
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return repr(v)


def render_file(model: dict[str, Any]) -> str:
    lines = []
    for k, v in model.get("top", {}).items():
        lines.append(f"{toml_str(k)} = {toml_value(v)}")
    if model["domain"] is not None:
        lines.append("[domain]")
        lines += [f"{toml_str(k)} = {toml_value(v)}" for k, v in model["domain"].items()]
    for p in model["properties"]:
        lines.append("[[property]]")
        lines += [f"{toml_str(k)} = {toml_value(v)}" for k, v in p.items()]
    return "\n".join(lines) + "\n"


@st.composite
def models(draw: st.DrawFn) -> dict[str, Any]:
    domain = None
    if draw(st.booleans()):
        domain = {}
        for name in draw(st.lists(st.sampled_from(INPUTS), unique=True)):
            a = draw(st.floats(-50, 50) | st.just(-math.inf))
            b = draw(st.floats(-50, 50) | st.just(math.inf))
            domain[name] = sorted([a, b])
    names = draw(st.lists(NAMES, min_size=1, max_size=4, unique=True))
    props = []
    for name in names:
        p: dict[str, Any] = {"name": name}
        if draw(st.booleans()):
            p["assume"] = draw(st.sampled_from(ASSUMES))
        p["guarantee"] = draw(st.sampled_from(GUARANTEES))
        if draw(st.booleans()):
            p["timeout"] = draw(st.floats(0.001, 1e4) | st.integers(1, 1000))
        if draw(st.booleans()):
            p["description"] = draw(st.text(max_size=20))
        props.append(p)
    return {"domain": domain, "properties": props}


def assert_matches(ps: PropertySet, model: dict[str, Any]) -> None:
    want_domain = {
        k: (None if v[0] == -math.inf else float(v[0]), None if v[1] == math.inf else float(v[1]))
        for k, v in (model["domain"] or {}).items()
    }
    assert ps.domain == want_domain
    assert len(ps.properties) == len(model["properties"])
    for got, p in zip(ps.properties, model["properties"], strict=True):
        assert got.name == p["name"]
        assert got.assume_text == p.get("assume", "true")
        assert got.guarantee_text == p["guarantee"]
        assert got.assume == parse(POLICY, p.get("assume", "true"), allow={"x"})
        assert got.guarantee == parse(POLICY, p["guarantee"])
        assert got.timeout == float(p.get("timeout", 30.0))
        assert got.description == p.get("description")


MUTATIONS = [
    "none",
    "drop guarantee",
    "duplicate name",
    "unknown key",
    "bad timeout",
    "non-string guarantee",
    "empty name",
    "unknown input",
    "low > high",
    "bad shape",
    "nan bound",
    "unknown top",
    "bad expression",
    "output in assume",
    "truncate",
    "insert char",
]


@settings(max_examples=300, deadline=None)
@given(models(), st.sampled_from(MUTATIONS), st.data())
def test_random_files_with_mutations(
    model: dict[str, Any], mutation: str, data: st.DataObject
) -> None:
    props = model["properties"]
    k = data.draw(st.integers(0, len(props) - 1))
    target = props[k]
    words: list[str] = []  # that the message must contain
    names_property = True
    if mutation == "drop guarantee":
        del target["guarantee"]
        words = ["guarantee"]
    elif mutation == "duplicate name":
        props.append({**props[k]})
        words = ["twice"]
    elif mutation == "unknown key":
        key = data.draw(st.sampled_from(["gaurantee", "assumption", "Name", "time_out"]))
        target[key] = "x"
        words = [key]
    elif mutation == "bad timeout":
        target["timeout"] = data.draw(
            st.sampled_from([0, -1, 0.0, -0.5, "10", True, math.inf, math.nan, [1]])
        )
        words = ["timeout"]
    elif mutation == "non-string guarantee":
        target["guarantee"] = data.draw(st.sampled_from([1, 2.5, True, ["accel <= 1"]]))
        words = ["guarantee", "string"]
    elif mutation == "empty name":
        target["name"] = data.draw(st.sampled_from(["", " ", "\t"]))
        words = ["name"]
    elif mutation in ("unknown input", "low > high", "bad shape", "nan bound"):
        names_property = False
        dom = model["domain"] = model["domain"] or {}
        name = data.draw(st.sampled_from(INPUTS))
        if mutation == "unknown input":
            name = data.draw(st.sampled_from(["sped", "accel", "Speed", "lane_offset"]))
            dom[name] = [0.0, 1.0]
        elif mutation == "low > high":
            dom[name] = [1.0, data.draw(st.floats(-10, 0.999))]
        elif mutation == "bad shape":
            dom[name] = data.draw(
                st.sampled_from([[1.0], [0.0, 1.0, 2.0], 1.0, "0:1", [True, 1.0], ["0", "1"], []])
            )
        else:
            dom[name] = data.draw(st.sampled_from([[math.nan, 1.0], [0.0, math.nan]]))
        words = [name, "[domain]"]
    elif mutation == "unknown top":
        names_property = False
        key = data.draw(st.sampled_from(["properties", "Domain", "assume", "x"]))
        model["top"] = {key: 1}
        words = [key]
    elif mutation == "bad expression":
        text, word = data.draw(
            st.sampled_from(
                [
                    ("accel ** 2 <= 1", "**"),
                    ("acel <= 1", "acel"),
                    ("open('f')", "open"),
                    ("speed * gap <= 1", "non-linear"),
                    ("accel <= 1 and", "column"),
                    ("accel.real <= 1", "attribute"),
                ]
            )
        )
        target["guarantee"] = text
        words = [word, "guarantee"]
    elif mutation == "output in assume":
        target["assume"] = "accel <= 1"
        words = ["assume", "accel"]
    text = render_file(model)
    if mutation == "truncate":
        text = text[: data.draw(st.integers(0, len(text)))]
    elif mutation == "insert char":
        at = data.draw(st.integers(0, len(text)))
        text = text[:at] + data.draw(st.characters(codec="utf-8")) + text[at:]
    try:
        ps = loads_properties(POLICY, text, source="f.toml")
    except PropertyError as exc:
        message = str(exc)
        assert message.startswith("f.toml: "), message
        if mutation == "none":
            raise
        for word in words:
            assert word in message, message
        if names_property and words:
            assert (
                repr(target["name"]) in message
                or f"property {k + 1}" in message
                or re.search(r"property \d+", message)
            ), message
        return
    assert mutation in ("none", "truncate", "insert char"), f"{mutation} was accepted"
    assert ps.source == "f.toml"
    if mutation == "none":
        assert_matches(ps, model)


@settings(max_examples=50, deadline=None)
@given(models(), st.data())
def test_files_with_invalid_utf8_bytes(
    tmp_path_factory: Any, model: dict[str, Any], data: st.DataObject
) -> None:
    raw = render_file(model).encode("utf-8")
    at = data.draw(st.integers(0, len(raw)))
    bad = data.draw(st.sampled_from([b"\xff", b"\xc3", b"\xe2\x82", b"\xed\xa0\x80", b"\x80"]))
    path = tmp_path_factory.mktemp("utf8") / "p.toml"
    path.write_bytes(raw[:at] + bad + raw[at:])
    with pytest.raises(PropertyError, match="UTF-8"):
        load_properties(POLICY, path)
