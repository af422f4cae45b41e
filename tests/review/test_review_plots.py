"""Output maps: the heatmap is the reference evaluator on the grid, the outlines are the
exact leaf regions of the slice, counterexamples are marked; the tree picture's SVG is
rebuilt from an allowlist."""

from __future__ import annotations

import numpy as np
import pytest

from icct.ir import IRError, evaluate, leaf_boxes, load
from icct.review import plots
from icct.review.picture import clean_svg

PENDULUM = "examples/inverted_pendulum.json"


def test_output_map_draws_the_evaluator_and_the_exact_leaf_regions() -> None:
    policy = load(PENDULUM)
    fixed = {"cart_position": 0.25, "cart_velocity": -1.0}
    fig = plots.output_map(
        policy,
        "pole_angle",
        "pole_angular_velocity",
        fixed=fixed,
        marks=[plots.Mark("p", [0.0, 0.1, 0.0, 0.5])],
        resolution=41,
    )
    ax = fig.axes[0]
    (img,) = ax.get_images()
    z = np.asarray(img.get_array())
    xs, ys = np.linspace(-0.2, 0.2, 41), np.linspace(-10, 10, 41)
    for r, c in ((0, 0), (20, 33), (40, 7)):
        x = [0.25, xs[c], -1.0, ys[r]]
        assert z[r, c] == evaluate(policy, x)[0]
    boxes = leaf_boxes(policy, {"cart_position": (0.25, 0.25), "cart_velocity": (-1.0, -1.0)})
    rects = sorted(
        (p.get_x(), p.get_y(), p.get_x() + p.get_width(), p.get_y() + p.get_height())
        for p in ax.patches
    )
    want = sorted((b[1].low, b[3].low, b[1].high, b[3].high) for b in boxes.values())
    assert np.allclose(rects, want, rtol=0, atol=1e-12)
    assert sorted(t.get_text() for t in ax.texts) == sorted(f"leaf {k}" for k in boxes)
    (line,) = ax.get_lines()
    assert list(line.get_xdata()) == [0.1] and list(line.get_ydata()) == [0.5]
    assert plots.png(fig)[:4] == b"\x89PNG"


def test_output_map_refuses_bad_axes() -> None:
    policy = load(PENDULUM)
    with pytest.raises(IRError, match="unknown input"):
        plots.output_map(policy, "nope", "pole_angle")
    with pytest.raises(IRError, match="different inputs"):
        plots.output_map(policy, "pole_angle", "pole_angle")
    with pytest.raises(IRError, match="unknown output"):
        plots.output_map(policy, "pole_angle", "cart_velocity", output="torque")


def test_discrete_map_and_default_axes() -> None:
    policy = load("examples/lane_change.json")
    assert plots.default_axes(policy) == ("headway", "left_gap")
    fig = plots.output_map(policy, "headway", "speed")
    (img,) = fig.axes[0].get_images()
    assert set(np.unique(np.asarray(img.get_array()))) <= {0, 1, 2}
    plots.png(fig)


def test_clean_svg_keeps_only_the_allowlist() -> None:
    policy = load(PENDULUM)
    svg = (
        '<?xml version="1.0"?><!DOCTYPE svg><svg xmlns="http://www.w3.org/2000/svg" '
        'xmlns:xlink="http://www.w3.org/1999/xlink" width="10pt" onload="x()">'
        '<script>alert(1)</script><!-- c --><g class="node" style="fill:url(http://e)">'
        '<title>n0</title><a xlink:href="http://e"><text x="1">a&nbsp;b&bogus;</text></a>'
        '<text onclick="y()" x="2">&lt;script&gt;</text></g>'
        "<foreignObject><div>z</div></foreignObject></svg>"
    )
    out = clean_svg(svg, policy)
    assert out.startswith('<svg width="10pt" role="img">')
    for bad in (
        "script>",
        "onload",
        "onclick",
        "style",
        "href",
        "http",
        "foreignObject",
        "<!--",
        "<a",
    ):
        assert bad not in out, bad
    assert 'data-node="0"' in out and 'class="node split"' in out
    assert "&lt;script&gt;" in out
