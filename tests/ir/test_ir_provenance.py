"""prune and specialize say in the description what they did, so an inherited "A 4-leaf ..."
does not describe a 2-leaf result without a word."""

from __future__ import annotations

import re
from pathlib import Path

from hypothesis import given

from icct.ir import load, prune, specialize, stats
from icct.ir.boxes import reachable
from tests.support.strategies import policies

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_prune_on_a_domain_says_so_and_keeps_the_original_text() -> None:
    p = load(EXAMPLES / "inverted_pendulum.json")
    q = prune(p, {"pole_angle": (0.02, 0.2)})
    assert q.description == (
        f"Pruned to pole_angle in [0.02, 0.2] (4 leaves -> 2 leaves). From: {p.description}"
    )


def test_specialize_names_the_fixed_values() -> None:
    p = load(EXAMPLES / "lane_change.json")
    q = specialize(p, {"driver_style": 0.5})
    assert q.description is not None
    assert q.description.startswith(
        "Specialized with driver_style = 0.5 (6 leaves -> 5 leaves). From: A small IDCT"
    )


def test_a_prune_that_changes_nothing_keeps_the_description() -> None:
    p = load(EXAMPLES / "inverted_pendulum.json")
    assert set(reachable(p)) == set(range(len(p.nodes)))
    assert prune(p).description == p.description


@given(policies())
def test_the_stated_leaf_counts_are_the_real_ones(policy) -> None:
    q = prune(policy)
    if q.description == policy.description:
        assert q.nodes == policy.nodes
        return
    m = re.match(
        r"Pruned to its declared domain \((\d+) lea(?:f|ves) -> (\d+) lea(?:f|ves)\)\.",
        q.description or "",
    )
    assert m is not None, q.description
    assert [int(m.group(1)), int(m.group(2))] == [stats(policy).leaves, stats(q).leaves]
    if policy.description:
        assert q.description.endswith(f" From: {policy.description}")
