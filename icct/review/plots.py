"""Pictures people would rather look at than read (matplotlib, drawn off-screen).

``output_map``: the deployed output (or action) over two chosen inputs with the others fixed,
as a heatmap, with every leaf's exact region drawn as a rectangle (from ``leaf_boxes`` of
the slice, so a boundary sits exactly where the tree switches) and counterexamples marked.
``trace_plot``: a recorded rollout step by step: the inputs against their declared domain,
the outputs, the leaf, and the steps outside the domain shaded.
"""

from __future__ import annotations

import io
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from icct.ir import IRError, Policy, Split, evaluate, leaf_boxes

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from icct.train.rollout import Trace

MAX_TRACE_INPUTS = 8


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def png(fig: Figure) -> bytes:
    """The figure as PNG bytes (closed afterwards)."""
    plt = _pyplot()
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=110, bbox_inches="tight", metadata={"Software": None})
    finally:
        plt.close(fig)
    return buf.getvalue()


def _label(policy: Policy, i: int) -> str:
    inp = policy.inputs[i]
    return f"{inp.name} [{inp.unit}]" if inp.unit else inp.name


def axis_range(
    policy: Policy, i: int, box: Mapping[str, tuple[float | None, float | None]] | None = None
) -> tuple[float, float]:
    """The range drawn for input i: its domain (narrowed by ``box``), or around the tree's
    thresholds on it where the domain is unbounded."""
    inp = policy.inputs[i]
    lo, hi = inp.low, inp.high
    if box and inp.name in box:
        blo, bhi = box[inp.name]
        lo = blo if lo is None else (lo if blo is None else max(lo, blo))
        hi = bhi if hi is None else (hi if bhi is None else min(hi, bhi))
    cuts = [n.threshold for n in policy.nodes if isinstance(n, Split) and n.feature == i]
    if lo is None or hi is None:
        span = (max(cuts) - min(cuts)) if cuts else 0.0
        pad = max(span * 0.25, 1.0)
        lo = (
            (min(cuts) - pad if cuts else (hi - 2.0 if hi is not None else -1.0))
            if lo is None
            else lo
        )
        hi = (max(cuts) + pad if cuts else lo + 2.0) if hi is None else hi
    if lo == hi:
        lo, hi = lo - 0.5, hi + 0.5
    return float(lo), float(hi)


def default_fixed(policy: Policy) -> dict[str, float]:
    """Where the inputs not on the axes are held: the middle of a bounded domain, else 0
    (or the bounded end nearest 0)."""
    fixed = {}
    for inp in policy.inputs:
        if inp.low is not None and inp.high is not None:
            fixed[inp.name] = (inp.low + inp.high) / 2
        else:
            lo = -math.inf if inp.low is None else inp.low
            hi = math.inf if inp.high is None else inp.high
            fixed[inp.name] = float(min(max(0.0, lo), hi))
    return fixed


def default_axes(policy: Policy) -> tuple[str, str]:
    """The two inputs the tree uses most (splits first, then leaf terms)."""
    if len(policy.inputs) < 2:
        raise IRError("an output map needs a policy with at least two inputs")
    score = [0.0] * len(policy.inputs)
    for node in policy.nodes:
        if isinstance(node, Split):
            score[node.feature] += 1.0
        for out in getattr(node, "outputs", ()):
            for t in out.terms:
                score[t.feature] += 1e-3
    order = sorted(range(len(score)), key=lambda i: (-score[i], i))
    return policy.inputs[order[0]].name, policy.inputs[order[1]].name


@dataclass(frozen=True)
class Mark:
    """A point to mark on a map (a counterexample), with its label."""

    label: str
    x: Sequence[float]


def output_map(
    policy: Policy,
    x_name: str,
    y_name: str,
    *,
    output: str | None = None,
    fixed: Mapping[str, float] | None = None,
    marks: Iterable[Mark] = (),
    resolution: int = 160,
    box: Mapping[str, tuple[float | None, float | None]] | None = None,
) -> Figure:
    """A heatmap of the deployed ``output`` (the action, for a discrete policy) over inputs
    ``x_name`` and ``y_name``; every other input held at ``fixed`` (default:
    ``default_fixed``). Leaf regions of the slice are outlined and labelled with their
    leaf id; ``marks`` are drawn where they fall (projected onto the two axes)."""
    ix, iy = policy.input_index(x_name), policy.input_index(y_name)
    if ix == iy:
        raise IRError("the two axes of an output map must be different inputs")
    held = default_fixed(policy)
    for name, v in (fixed or {}).items():
        policy.input_index(name)
        held[name] = float(v)
    j = 0
    if not policy.is_discrete:
        if output is not None and output not in policy.output_names:
            raise IRError(
                f"unknown output {output!r}; outputs are: {', '.join(policy.output_names)}"
            )
        j = policy.output_names.index(output) if output is not None else 0
    elif output is not None:
        raise IRError("a discrete policy has no continuous output to map; its action is drawn")
    x_lo, x_hi = axis_range(policy, ix, box)
    y_lo, y_hi = axis_range(policy, iy, box)
    xs = np.linspace(x_lo, x_hi, resolution)
    ys = np.linspace(y_lo, y_hi, resolution)
    gx, gy = np.meshgrid(xs, ys)
    X = np.empty((gx.size, len(policy.inputs)))
    for k, inp in enumerate(policy.inputs):
        X[:, k] = held[inp.name]
    X[:, ix], X[:, iy] = gx.ravel(), gy.ravel()
    values = evaluate(policy, X)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    extent = (x_lo, x_hi, y_lo, y_hi)
    if policy.is_discrete:
        names = list(policy.actions or ())
        cmap = plt.get_cmap("tab10", max(len(names), 1))
        img = ax.imshow(
            values.reshape(gx.shape),
            origin="lower",
            extent=extent,
            aspect="auto",
            cmap=cmap,
            vmin=-0.5,
            vmax=len(names) - 0.5,
            interpolation="nearest",
        )
        bar = fig.colorbar(img, ax=ax, ticks=range(len(names)))
        bar.ax.set_yticklabels(names)
        bar.set_label("action")
        title = "deployed action"
    else:
        out = policy.outputs[j]
        z = values[:, j].reshape(gx.shape)
        img = ax.imshow(
            z, origin="lower", extent=extent, aspect="auto", cmap="viridis", interpolation="nearest"
        )
        bar = fig.colorbar(img, ax=ax)
        bar.set_label(f"{out.name} [{out.unit}]" if out.unit else out.name)
        title = f"deployed {out.name}"
    _leaf_outlines(ax, policy, ix, iy, held, extent)
    for k, m in enumerate(marks):
        ax.plot(
            m.x[ix],
            m.x[iy],
            marker="X",
            markersize=11,
            color="#d62728",
            markeredgecolor="white",
            linestyle="none",
            label=f"counterexample: {m.label}" if k < 6 else None,
        )
    if any(True for _ in marks):
        ax.legend(loc="upper left", fontsize=7, framealpha=0.85)
    others = [
        f"{inp.name} = {held[inp.name]:.6g}"
        for k, inp in enumerate(policy.inputs)
        if k not in (ix, iy)
    ]
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(y_lo, y_hi)
    ax.set_xlabel(_label(policy, ix))
    ax.set_ylabel(_label(policy, iy))
    ax.set_title(title + ("" if not others else "\n" + _wrap(", ".join(others))), fontsize=9)
    return fig


def _wrap(text: str, width: int = 90) -> str:
    lines, line = [], ""
    for word in text.split(", "):
        if line and len(line) + len(word) > width:
            lines.append(line + ",")
            line = word
        else:
            line = f"{line}, {word}" if line else word
    return "\n".join([*lines, line])


def _leaf_outlines(
    ax: Any,
    policy: Policy,
    ix: int,
    iy: int,
    held: Mapping[str, float],
    extent: tuple[float, float, float, float],
) -> None:
    """Each leaf region of the slice (other inputs at ``held``) as an outlined rectangle."""
    from matplotlib.patches import Rectangle

    x_lo, x_hi, y_lo, y_hi = extent
    slice_domain = {
        inp.name: (held[inp.name], held[inp.name])
        for k, inp in enumerate(policy.inputs)
        if k not in (ix, iy)
    }
    slice_domain[policy.inputs[ix].name] = (x_lo, x_hi)
    slice_domain[policy.inputs[iy].name] = (y_lo, y_hi)
    try:
        boxes = leaf_boxes(policy, slice_domain)
    except IRError:  # a held value outside the declared domain: no leaf is reached there
        return
    for leaf, b in boxes.items():
        a0, a1 = max(b[ix].low, x_lo), min(b[ix].high, x_hi)
        c0, c1 = max(b[iy].low, y_lo), min(b[iy].high, y_hi)
        ax.add_patch(
            Rectangle((a0, c0), a1 - a0, c1 - c0, fill=False, edgecolor="white", linewidth=1.4)
        )
        ax.text(
            (a0 + a1) / 2,
            (c0 + c1) / 2,
            f"leaf {leaf}",
            color="white",
            fontsize=8,
            ha="center",
            va="center",
            bbox={"facecolor": "black", "alpha": 0.35, "pad": 1.5, "linewidth": 0},
        )


def trace_plot(trace: Trace) -> Figure:
    """A recorded rollout, step by step (episodes one after another): up to 8 inputs (those
    the tree uses first) against their declared domain, the outputs or the action, the
    leaf, and every step whose input lay outside the domain shaded red."""
    policy = trace.policy
    used = sorted(
        range(len(policy.inputs)),
        key=lambda i: (-sum(isinstance(n, Split) and n.feature == i for n in policy.nodes), i),
    )
    shown = sorted(used[:MAX_TRACE_INPUTS])
    rows = len(shown) + 2
    plt = _pyplot()
    fig, axes = plt.subplots(rows, 1, figsize=(9, 1.35 * rows + 1), sharex=True)
    t = np.arange(trace.steps)
    outside = ~trace.in_domain
    starts = np.flatnonzero(trace.step == 0)[1:]
    for ax in axes:
        for s in starts:
            ax.axvline(s - 0.5, color="grey", linewidth=0.8, linestyle=":")
        if outside.any():
            ax.fill_between(
                t,
                0,
                1,
                where=outside,
                transform=ax.get_xaxis_transform(),
                color="#d62728",
                alpha=0.15,
                step="mid",
                linewidth=0,
            )
    for ax, i in zip(axes, shown, strict=False):
        inp = policy.inputs[i]
        ax.plot(t, trace.inputs[:, i], linewidth=1)
        for bound in (inp.low, inp.high):
            if bound is not None:
                ax.axhline(bound, color="black", linewidth=0.8, linestyle="--")
        ax.set_ylabel(_label(policy, i), fontsize=7, rotation=0, ha="right", va="center")
    ax = axes[len(shown)]
    if policy.is_discrete:
        ax.step(t, trace.outputs, where="mid", linewidth=1)
        ax.set_yticks(range(len(policy.actions or ())), list(policy.actions or ()))
        ax.set_ylabel("action", fontsize=7, rotation=0, ha="right", va="center")
    else:
        for j, out in enumerate(policy.outputs):
            ax.plot(t, trace.outputs[:, j], linewidth=1, label=out.name)
        ax.set_ylabel("outputs", fontsize=7, rotation=0, ha="right", va="center")
        if len(policy.outputs) > 1:
            ax.legend(fontsize=7, loc="upper right")
    ax = axes[-1]
    leaves = list(policy.leaf_ids())
    ax.step(
        t, [leaves.index(int(v)) for v in trace.leaf], where="mid", linewidth=1, color="#444444"
    )
    ax.set_yticks(range(len(leaves)), [str(v) for v in leaves])
    ax.set_ylabel("leaf", fontsize=7, rotation=0, ha="right", va="center")
    ax.set_xlabel("step (episodes one after another; red: input outside the declared domain)")
    inside = trace.steps - trace.outside
    fig.suptitle(
        f"{trace.env_id}: {len(trace.returns)} episodes, {trace.steps} steps, "
        f"{inside} inside the declared domain",
        fontsize=10,
    )
    return fig
