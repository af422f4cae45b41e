"""Pictures, text and ``icct info`` mark the nodes no input of the declared domain reaches."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from hypothesis import given, settings

from export import to_text
from export.dot import DEAD_COLOUR, to_dot
from icct.cli import main
from icct.ir import Policy, load, reachable
from tests.support.strategies import policies

LANE = Path(__file__).resolve().parents[2] / "examples" / "lane_change.json"


def _grey_nodes(dot: str) -> set[int]:
    return {
        int(m.group(1))
        for m in re.finditer(r"^  n(\d+) \[(.*)\];$", dot, re.M)
        if DEAD_COLOUR in m.group(2)
    }


def test_the_example_leaf_that_is_never_reached_is_grey_and_counted() -> None:
    dot = to_dot(load(LANE))
    assert _grey_nodes(dot) == {8}
    assert "leaf 8 (never reached)" in dot and "5 of 6 leaves are reached" in dot
    assert re.search(r'n7 -> n8 \[label="yes", style="dashed"', dot)


@settings(max_examples=60, deadline=None)
@given(policies())
def test_exactly_the_unreachable_nodes_are_grey(policy: Policy) -> None:
    assert _grey_nodes(to_dot(policy)) == set(range(len(policy.nodes))) - reachable(policy)


def test_text_forms_name_the_leaves_without_a_rule() -> None:
    policy = load(LANE)
    for style in ("paragraph", "rules", "markdown"):
        assert "Leaf 8 is never reached (no rule)." in to_text(policy, style)


def test_info_counts_reachable_leaves(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(LANE), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["leaves"] == 6 and doc["reachable_leaves"] == 5
    assert main(["info", str(LANE)]) == 0
    assert (
        "5 of 6 leaves reachable in the declared domain: leaf 8 is never reached"
        in capsys.readouterr().out
    )
