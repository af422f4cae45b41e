"""The fast path of ``icct.ir.loads`` for big canonical files accepts exactly what the
strict path accepts, gives the same policy bit for bit, and fails with the same error (the
same message and JSON path) on every damaged text."""

from __future__ import annotations

import pytest
from hypothesis import given, settings

import icct.ir.jsonio as jsonio
from icct.ir import (
    CategoricalLeaf,
    ConstantLeaf,
    Input,
    IRError,
    LinearLeaf,
    LinearOutput,
    Output,
    Policy,
    Split,
    Term,
    Transform,
    dumps,
    loads,
)
from tests.ir.test_jsonio import _bits
from tests.support.strategies import policies


def strict(text: str) -> Policy:
    return jsonio.from_document(jsonio._decode(text))


def outcome(load: object, text: str) -> tuple[str, object]:
    try:
        return "ok", dumps(load(text))  # type: ignore[operator]
    except IRError as exc:
        return "error", (exc.reason, exc.path)


@pytest.fixture
def fast_always(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(jsonio, "_FAST_MIN_CHARS", 0)


@settings(max_examples=200, deadline=None)
@given(policies())
def test_canonical_texts_take_the_fast_path_and_round_trip(policy: Policy) -> None:
    text = dumps(policy)
    fast = jsonio._fast_loads(text)
    if len(policy.nodes) > 1 or '\n  "nodes": [\n' in text:
        assert fast is not None
    if fast is not None:
        assert fast == policy and _bits(fast) == _bits(policy) and dumps(fast) == text
        assert fast == strict(text)


def base_continuous() -> str:
    p = Policy(
        "p",
        [Input("a", low=-1.0, high=1.0), Input("b")],
        [Output("y", transform=Transform("clip", -2.0, 2.0)), Output("z")],
        [
            Split(0, "<=", 0.25, 1, 2),
            Split(1, "<", -0.0, 3, 4),
            LinearLeaf(
                [LinearOutput(0.5, [Term(1, 2.0), Term(0, -1e-300)]), LinearOutput(-1.0, [])]
            ),
            ConstantLeaf([1.0, 2.5e-10]),
            ConstantLeaf([-3.0, 1e300]),
        ],
        metadata={"source": "test", "n": [1, 2.5, None]},
    )
    return dumps(p)


def base_discrete() -> str:
    p = Policy(
        "d",
        [Input("a", low=0.0, high=1.0)],
        [],
        [Split(0, "<=", 0.5, 1, 2), CategoricalLeaf([0.25, 0.75]), CategoricalLeaf([1.0, 0.0])],
        actions=["left", "right"],
    )
    return dumps(p)


CONTINUOUS = [
    ('"threshold": 0.25', '"threshold": 1e999'),
    ('"threshold": 0.25', '"threshold": -0'),
    ('"threshold": 0.25', '"threshold": 1'),
    ('"threshold": 0.25', '"threshold": 25e-2'),
    ('"threshold": 0.25', '"threshold": 2.5E-1'),
    ('"threshold": 0.25', '"threshold": NaN'),
    ('"threshold": 0.25', '"threshold": "0.25"'),
    ('"values": [1.0, 2.5e-10]', '"values": [1.0, 2.5e+400]'),
    ('"values": [1.0, 2.5e-10]', '"values": [1.0]'),
    ('"values": [1.0, 2.5e-10]', '"values": []'),
    ('"kind": "constant", "values"', '"kind": "constant", "probs"'),
    ('"kind": "constant", "values": [1.0, 2.5e-10]', '"kind": "categorical", "probs": [1.0, 0.0]'),
    ('"true": 1', '"true": 7'),
    ('"true": 1', '"true": 2'),
    ('"true": 1', '"true": 0'),
    ('"true": 1', '"true": 100000000000000000000000000000'),
    ('"true": 1', '"true": -1'),
    ('"feature": 0, "op"', '"feature": 5, "op"'),
    ('"feature": 0, "op"', '"feature": true, "op"'),
    ('"op": "<="', '"op": "<<"'),
    ('"bias": 0.5', '"bias": 1e999'),
    ('"coef": 2.0', '"coef": -1e400'),
    ('{"feature": 1, "coef": 2.0}', '{"feature": 0, "coef": 2.0}'),
    ('{"feature": 1, "coef": 2.0}', '{"coef": 2.0, "feature": 1}'),
    ('"false": 2}', '"false": 2, "x": 1}'),
    ('"false": 2}', '"false":2}'),
    ('"name": "p"', '"name": "p", "name": "q"'),
    ('"source": "test"', '"source": NaN'),
    ('"n": [1, 2.5, null]', '"n": [1, 2.5, null'),
    ('"n": [1, 2.5, null]', '"n": [1, 1e999]'),
    ('"format": "icct.tree"', '"format": "icct.trees"'),
    ('"version": 1', '"version": 2'),
    ('"low": -1.0', '"low": 2.0'),
    ('"high": 1.0', '"high": 1e999'),
    ('"kind": "clip", "low": -2.0', '"kind": "clip", "low": 3.0'),
    ('\n  "nodes": [\n', '\n  "nodes" : [\n'),
    ("\n  ]", '\n  ],\n  "nodes": []'),
    ('"metadata": {', '"metadata": {"nodes": [], '),
]
DISCRETE = [
    ('"probs": [0.25, 0.75]', '"probs": [0.25, 0.5]'),
    ('"probs": [0.25, 0.75]', '"probs": [-0.25, 1.25]'),
    ('"probs": [0.25, 0.75]', '"probs": [1]'),
    ('"probs": [0.25, 0.75]', '"probs": []'),
    ('"kind": "categorical", "probs": [1.0, 0.0]', '"kind": "constant", "values": [1.0, 0.0]'),
    ('"actions": ["left", "right"]', '"actions": ["left", "left"]'),
]


@pytest.mark.parametrize(
    ("base", "old", "new"),
    [("c", o, n) for o, n in CONTINUOUS] + [("d", o, n) for o, n in DISCRETE],
)
def test_damaged_texts_fail_or_pass_as_on_the_strict_path(
    base: str, old: str, new: str, fast_always: None
) -> None:
    text = base_continuous() if base == "c" else base_discrete()
    assert old in text
    damaged = text.replace(old, new, 1)
    assert outcome(loads, damaged) == outcome(strict, damaged)


def test_a_nodes_key_nested_deeper_is_not_taken_for_the_nodes(fast_always: None) -> None:
    """A canonical-looking node block inside another value (here: metadata written before
    the real nodes) is not the policy's nodes."""
    text = base_continuous()
    head, rest = text.split('  "inputs"', 1)
    fake = (
        '  "metadata": {"x": {\n  "nodes": [\n'
        '    {"leaf": {"kind": "constant", "values": [9.0, 9.0]}}\n  ]}},\n'
    )
    damaged = (
        head
        + fake
        + '  "inputs"'
        + rest.replace(',\n  "metadata": {"source": "test", "n": [1, 2.5, null]}', "")
    )
    assert jsonio._fast_loads(damaged) is None
    assert outcome(loads, damaged) == outcome(strict, damaged)
    assert outcome(loads, damaged)[0] == "ok"


@pytest.mark.parametrize("enabled", [True, False])
@pytest.mark.parametrize("damaged", [False, True])
def test_a_big_load_leaves_the_cycle_collector_as_it_found_it(
    enabled: bool, damaged: bool, fast_always: None
) -> None:
    """The collector is paused while a big text is read, and restored after it, also when
    the text is bad."""
    import gc

    text = base_continuous().replace('"op": "<="', '"op": "=="' if damaged else '"op": "<="')
    was = gc.isenabled()
    try:
        if not enabled:
            gc.disable()
        if damaged:
            with pytest.raises(IRError, match="op must be one of"):
                loads(text)
        else:
            loads(text)
        assert gc.isenabled() == enabled
    finally:
        if was:
            gc.enable()
