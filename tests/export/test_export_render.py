"""Pictures and text: DOT that ``dot`` parses, the threshold printing rule, and paragraphs
whose conditions, read back and evaluated, select the leaf the evaluator picks."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from export import ExportError, render, to_dot, to_text
from export.dot import PATH_COLOUR
from export.numbers import Numbers
from export.text import rules
from icct.ir import (
    ConstantLeaf,
    Input,
    Output,
    Policy,
    Split,
    evaluate,
    leaf_boxes,
    leaf_index,
    load,
    path,
)
from tests.export.test_export_codegen import EXAMPLES
from tests.export.test_export_injection import nasty
from tests.support.export_helpers import export_policies
from tests.support.strategies import domain_samples, threshold_probes

DOT = shutil.which("dot")
needs_dot = pytest.mark.skipif(
    DOT is None, reason="graphviz's dot program is not installed (apt-get install graphviz)"
)
OPS = {
    "≤": lambda a, b: a <= b,
    "<": lambda a, b: a < b,
    "≥": lambda a, b: a >= b,
    ">": lambda a, b: a > b,
}


def dot_json(text: str) -> dict:
    out = subprocess.run(
        [DOT or "dot", "-Tjson"], input=text.encode(), capture_output=True, check=True
    )
    return json.loads(out.stdout)


def check_dot_structure(policy: Policy, text: str) -> dict:
    graph = dot_json(text)
    names = {o["name"] for o in graph.get("objects", [])}
    assert names == {f"n{i}" for i in range(len(policy.nodes))}
    by_id = {o["_gvid"]: o["name"] for o in graph.get("objects", [])}
    edges = {(by_id[e["tail"]], by_id[e["head"]], e["label"]) for e in graph.get("edges", [])}
    want = set()
    for i, node in enumerate(policy.nodes):
        if isinstance(node, Split):
            want |= {(f"n{i}", f"n{node.true}", "yes"), (f"n{i}", f"n{node.false}", "no")}
    assert edges == want
    return graph


@needs_dot
@settings(max_examples=15, deadline=None)
@given(export_policies(), st.integers(0, 2**31))
def test_dot_parses_and_has_the_tree(policy: Policy, seed: int) -> None:
    x = domain_samples(policy, np.random.default_rng(seed), 1)[0]
    text = to_dot(policy, highlight=x)
    check_dot_structure(policy, text)
    on = set(path(policy, x))
    for line in text.splitlines():
        m = re.match(r"  n(\d+) \[", line)
        if m:
            assert (PATH_COLOUR in line) == (int(m.group(1)) in on), line


@needs_dot
@pytest.mark.parametrize("discrete", [False, True])
def test_dot_with_nasty_names_parses_to_the_same_tree(discrete: bool) -> None:
    policy = nasty(discrete)
    graph = check_dot_structure(policy, to_dot(policy, highlight=[0.1] * 9))
    labels = " ".join(o.get("label", "") for o in graph["objects"])
    assert "EVIL_A" in labels and "EVIL_B" in graph["label"]  # shown, as text in labels


def test_dot_is_deterministic_with_stable_ids() -> None:
    policy = load(EXAMPLES / "inverted_pendulum.json")
    a = to_dot(policy)
    assert a == to_dot(load(EXAMPLES / "inverted_pendulum.json"))
    assert 'n0 [label="pole_angle ≤ 0.013 rad"' in a
    assert "force = 8.5·pole_angle + 1.9·pole_angular_velocity - 0.4" in a
    assert "squashed by tanh into [-3, 3] N" in a
    assert 'n0 -> n1 [label="yes"]' in a and 'n0 -> n4 [label="no"]' in a
    lane = to_dot(load(EXAMPLES / "lane_change.json"))
    assert "slow_down: 0.9" in lane


@needs_dot
def test_render_svg_and_png() -> None:
    policy = load(EXAMPLES / "inverted_pendulum.json")
    svg = render(policy, "svg", highlight=[0.1, 0.05, 0.0, 0.5])
    assert svg.lstrip().startswith(b"<?xml") and b"<svg" in svg and b"#c0392b" in svg
    assert render(policy, "png").startswith(b"\x89PNG\r\n\x1a\n")
    with pytest.raises(ExportError, match="format"):
        render(policy, "gif")


def test_render_without_dot_names_the_fix(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PATH", "")
    with pytest.raises(ExportError, match="apt-get install graphviz"):
        render(load(EXAMPLES / "inverted_pendulum.json"), "svg")


def test_highlight_must_fit_the_policy() -> None:
    with pytest.raises(ExportError, match="highlight"):
        to_dot(load(EXAMPLES / "inverted_pendulum.json"), highlight=[1.0])


def one_feature(
    thresholds: list[tuple[str, float]], low: float | None = None, high: float | None = None
) -> Policy:
    """A chain of splits on x, one per threshold, each true side a constant leaf."""
    nodes: list[object] = []
    for k, (op, t) in enumerate(thresholds):
        base = len(nodes)
        nodes += [Split(0, op, t, base + 1, base + 2), ConstantLeaf((float(k),))]
    nodes.append(ConstantLeaf((-1.0,)))
    return Policy("chain", [Input("x", "m", low, high)], [Output("y")], nodes)


def test_threshold_rule_adds_digits_when_rounding_misleads() -> None:
    p = one_feature([("<", 0.30000000000000004), ("<=", 0.30000000000000004)])
    n = Numbers(p, 4)
    assert n.boundary(0, 0.30000000000000004, le=False) == "0.30000000000000004"  # x = 0.3 < t
    assert n.boundary(0, 0.30000000000000004, le=True) == "0.3"  # 0.3 <= t holds, as shown
    p = one_feature([("<=", 1.00001), ("<=", 1.00002)])
    n = Numbers(p, 3)
    # "1" is faithful for the first; for the second it would put 1.00001 between the printed
    # and the true threshold (and merge the two), so it gets the digits to stay apart.
    assert (n.boundary(0, 1.00001, le=True), n.boundary(0, 1.00002, le=True)) == ("1", "1.00002")
    p = one_feature([("<=", 0.99999)], high=1.0)  # "1" would be the domain bound itself
    assert Numbers(p, 2).boundary(0, 0.99999, le=True) == "0.99999"
    p = one_feature([("<=", 0.013)])
    assert Numbers(p, 2).boundary(0, 0.013, le=True) == "0.013"
    assert Numbers(p, 1).boundary(0, 0.0123456, le=True) == "0.01"
    assert Numbers(p, None).boundary(0, 0.0123456, le=True) == "0.0123456"
    with pytest.raises(ExportError, match="precision"):
        Numbers(p, 0)


@settings(max_examples=40, deadline=None)
@given(export_policies(discrete=False), st.integers(1, 6))
def test_every_printed_boundary_obeys_the_rule(policy: Policy, precision: int) -> None:
    numbers = Numbers(policy, precision)
    for i, node in enumerate(policy.nodes):
        if not isinstance(node, Split):
            continue
        t = node.threshold
        le = node.op == "<="
        d = float(numbers.boundary(node.feature, t, le))
        assert d <= t if le else d >= t, (i, t, d)
        for m in numbers.landmarks[node.feature]:
            if m != t:
                assert (d < m) == (t < m) and d != m, (t, d, m)


# ------------------------------------------------------------------ reading paragraphs back
NUMBER = r"-?(?:\d+(?:\.\d*)?|\.\d+)(?:e-?\d+)?"
COND_RANGE = re.compile(rf"^({NUMBER}) (≤|<) (\S+) (≤|<) ({NUMBER})(?: \S+)?$")
COND_ONE = re.compile(rf"^(\S+) (≤|<|≥|>) ({NUMBER})(?: \S+)?$")


def parse_conditions(policy: Policy, text: str) -> list[tuple[int, str, float]]:
    """``(feature, op, value)`` meaning ``x[feature] op value``."""
    if not text:
        return []
    result = []
    for chunk in text.split(" and "):
        m = COND_RANGE.match(chunk)
        if m:
            f = policy.input_index(m.group(3))
            result += [
                (f, "≥" if m.group(2) == "≤" else ">", float(m.group(1))),
                (f, m.group(4), float(m.group(5))),
            ]
            continue
        m = COND_ONE.match(chunk)
        assert m, chunk
        result.append((policy.input_index(m.group(1)), m.group(2), float(m.group(3))))
    return result


def parse_paragraphs(policy: Policy, text: str) -> list[tuple[list, str]]:
    """Every rule paragraph: (conditions, consequence text)."""
    found = []
    for para in text.split("\n\n"):
        para = para.strip()
        if para.startswith("If "):
            conds, sep, then = para[3:].partition(", then ")
            assert sep, para
            found.append((parse_conditions(policy, conds), then.rstrip(".")))
        elif para.startswith("In every case, "):
            found.append(([], para[len("In every case, ") :].rstrip(".")))
    return found


def holds(conds: list[tuple[int, str, float]], X: np.ndarray) -> np.ndarray:
    ok = np.ones(len(X), dtype=bool)
    for f, op, v in conds:
        ok &= OPS[op](X[:, f], v)
    return ok


def parse_value(policy: Policy, phrase: str, x: np.ndarray) -> tuple[float, bool]:
    """The number a consequence phrase gives at input ``x``, and whether it is the deployed
    output (constant leaves) or the leaf value before the transform."""
    rest = phrase.partition(" = ")[2]
    expr = re.split(r", (?:clipped to|squashed by tanh into) ", rest)[0]
    unit = f" {policy.outputs[0].unit}"
    expr = expr.removesuffix(unit)
    tokens = expr.replace(" - ", " + -").split(" + ")
    total = 0.0
    for tok in tokens:
        coef, dot, var = tok.partition("·")
        total += float(coef) * (float(x[policy.input_index(var)]) if dot else 1.0)
    return total, "·" not in expr


@settings(max_examples=40, deadline=None)
@given(export_policies(), st.integers(0, 2**31))
def test_paragraph_conditions_select_the_evaluators_leaf(policy: Policy, seed: int) -> None:
    text = to_text(policy, precision=None)
    paragraphs = parse_paragraphs(policy, text)
    boxes = leaf_boxes(policy)
    assert len(paragraphs) == len(boxes)  # one sub-paragraph per reachable leaf
    rng = np.random.default_rng(seed)
    X = np.concatenate([domain_samples(policy, rng, 100), threshold_probes(policy, rng)])
    leaves = leaf_index(policy, X)
    which = np.stack([holds(c, X) for c, _ in paragraphs], axis=1)
    assert (which.sum(axis=1) == 1).all()  # exactly one rule applies to each domain input
    picked = np.array(list(boxes))[which.argmax(axis=1)]
    np.testing.assert_array_equal(picked, leaves)
    if policy.is_discrete:
        assert policy.actions is not None
        want = evaluate(policy, X)
        for r in range(0, len(X), 7):
            then = paragraphs[which[r].argmax()][1]
            assert then.startswith(f"the action is {policy.actions[want[r]]} ")
        return
    raw, deployed = evaluate(policy, X, raw=True), evaluate(policy, X)
    for r in range(0, len(X), 7):
        phrases = paragraphs[which[r].argmax()][1].split("; ")
        assert len(phrases) == len(policy.outputs)
        for j, phrase in enumerate(phrases):
            assert phrase.startswith(f"{policy.outputs[j].name} = ")
            value, is_deployed = parse_value(policy, phrase, X[r])
            want = deployed[r, j] if is_deployed else raw[r, j]
            assert math.isclose(value, want, rel_tol=1e-12, abs_tol=1e-12), (phrase, want)


@settings(max_examples=25, deadline=None)
@given(export_policies(), st.integers(0, 2**31))
def test_rounded_paragraphs_only_disagree_between_printed_and_true_thresholds(
    policy: Policy, seed: int
) -> None:
    paragraphs = parse_paragraphs(policy, to_text(policy, precision=3))
    X = domain_samples(policy, np.random.default_rng(seed), 200)
    which = np.stack([holds(c, X) for c, _ in paragraphs], axis=1)
    picked = np.array(list(leaf_boxes(policy)))[which.argmax(axis=1)]
    wrong = (which.sum(axis=1) != 1) | (picked != leaf_index(policy, X))
    exact = {
        (f, v)
        for c, _ in parse_paragraphs(policy, to_text(policy, precision=None))
        for f, _, v in c
    }
    shown = {(f, v) for c, _ in paragraphs for f, _, v in c}
    for r in np.flatnonzero(wrong):  # such an input lies within rounding of a threshold
        assert any(abs(X[r, f] - v) <= 1e-3 * max(1.0, abs(v)) for f, v in exact | shown), X[r]


def test_paragraph_merges_ranges_drops_domain_bounds_and_keeps_units() -> None:
    p = Policy(
        "p",
        [Input("speed", "m/s", 0.0, 40.0), Input("gap", "m", None, None)],
        [Output("accel", "m/s^2")],
        [
            Split(0, "<=", 10.0, 1, 2),
            Split(0, "<", 5.0, 3, 4),
            ConstantLeaf((3.0,)),
            ConstantLeaf((1.0,)),
            ConstantLeaf((2.0,)),
        ],
    )
    text = to_text(p)
    assert "If speed < 5 m/s, then accel = 1 m/s^2." in text
    assert "If 5 ≤ speed ≤ 10 m/s, then accel = 2 m/s^2." in text
    assert "If speed > 10 m/s, then accel = 3 m/s^2." in text
    assert "0 ≤ speed" not in text.split("\n\n", 2)[2]  # domain-implied ends are dropped
    assert "gap unbounded" in text
    rules_text = to_text(p, "rules")
    assert len(rules_text.strip().splitlines()) == 1 + 3
    assert "rule 3 (leaf 4): if 5 <= speed <= 10 then accel = 2 m/s^2" in rules_text
    md = to_text(p, "markdown")
    assert md.count("\n1. ") == 1 and "\n3. " in md and "| speed | m/s | [0, 40] |" in md
    with pytest.raises(ExportError, match="style"):
        to_text(p, "haiku")


def test_unreachable_leaves_get_no_paragraph() -> None:
    lane = load(EXAMPLES / "lane_change.json")  # node 7 can never be taken: leaf 8 unreachable
    assert len(rules(lane)) == 5 and 8 not in [r.leaf for r in rules(lane)]
    text = to_text(lane)
    assert text.count("\n\nIf ") == 5
