"""A picture of a closed-loop result (``icct closed-loop --plot``): reachable sets projected
onto two states, the safe set's boundaries, the initial box, the invariant and any
counterexample trajectory. matplotlib, imported only here."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..expressions import Formula, nnf
from ..lp_properties import cases
from ..plants import Plant
from .common import ClosedLoopResult, state_policy
from .pieces import Affine, Piece, supports

if TYPE_CHECKING:  # matplotlib is imported only when a picture is drawn
    from matplotlib.axes import Axes

_DIRECTIONS = 16  # support directions per projected polygon
_MAX_POLYGONS = 400  # steps are thinned to keep the picture (and its LPs) small


def polygon(pieces: Sequence[Piece], i: int, j: int, n: int) -> list[np.ndarray]:
    """Outer polygons (vertices, counter-clockwise) of each piece projected onto states
    (i, j), from supports in evenly spaced directions."""
    angles = np.linspace(0, 2 * math.pi, _DIRECTIONS, endpoint=False)
    D = np.zeros((_DIRECTIONS, n))
    D[:, i], D[:, j] = np.cos(angles), np.sin(angles)
    f = Affine(D, np.zeros(_DIRECTIONS), np.zeros(_DIRECTIONS))
    out = []
    for h in supports([(p, f) for p in pieces]):
        verts = []
        for k in range(_DIRECTIONS):
            a, b = D[k, [i, j]], D[(k + 1) % _DIRECTIONS, [i, j]]
            M = np.array([a, b])
            if abs(np.linalg.det(M)) < 1e-12 or not np.isfinite(h).all():
                continue
            verts.append(np.linalg.solve(M, [h[k], h[(k + 1) % _DIRECTIONS]]))
        if verts:
            out.append(np.array(verts))
    return out


def draw(
    result: ClosedLoopResult,
    plant: Plant,
    safe: Formula,
    init: tuple[np.ndarray, np.ndarray],
    path: str | Path,
    states: tuple[int, int] = (0, 1),
) -> None:
    """Write the picture as PNG (atomically, by the caller's writer)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon, Rectangle

    i, j = states
    n = plant.n
    fig, ax = plt.subplots(figsize=(7.5, 6), dpi=110)
    sets = result.sets if result.invariant is None and result.sets else []
    if sets:
        stride = max(1, math.ceil(sum(len(s) for s in sets) / _MAX_POLYGONS))
        chosen = list(range(0, len(sets), stride))
        if chosen[-1] != len(sets) - 1:
            chosen.append(len(sets) - 1)
        cmap = plt.get_cmap("viridis")
        for k in reversed(chosen):  # the last steps first: earlier sets stay on top
            for verts in polygon(sets[k], i, j, n):
                ax.add_patch(
                    Polygon(
                        verts,
                        closed=True,
                        alpha=0.35,
                        lw=0.6,
                        facecolor=cmap(k / max(1, len(sets) - 1)),
                        edgecolor=cmap(k / max(1, len(sets) - 1)),
                    )
                )
        sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, len(sets) - 1))
        fig.colorbar(sm, ax=ax, label="step" if result.invariant is None else "round")
    lo, hi = init
    ax.add_patch(
        Rectangle(
            (lo[i], lo[j]),
            hi[i] - lo[i],
            hi[j] - lo[j],
            fill=False,
            lw=1.5,
            ec="black",
            label="initial box",
        )
    )
    if result.invariant is not None:
        A, b = np.array(result.invariant["A"]), np.array(result.invariant["b"])
        S = Piece(
            A[2 * n :], b[2 * n :], -b[n : 2 * n], b[:n], np.eye(n), np.zeros(n), np.zeros(n), 0
        )
        for verts in polygon([S], i, j, n):
            ax.add_patch(
                Polygon(verts, closed=True, fill=False, lw=2, ec="tab:green", label="invariant")
            )
    if result.trajectory is not None:
        tr = result.trajectory
        ax.plot(tr[:, i], tr[:, j], "-o", ms=3, color="tab:red", label="counterexample")
        ax.plot(tr[-1, i], tr[-1, j], "X", ms=10, color="tab:red")
    ax.autoscale_view()
    _include_boundaries(ax, plant, safe, i, j)
    _safe_lines(ax, plant, safe, i, j)
    ax.set_xlabel(plant.state[i])
    ax.set_ylabel(plant.state[j])
    ax.set_title(f"{result.status}: {result.method.split(':')[0]}")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, format="png")
    plt.close(fig)


def _include_boundaries(ax: Axes, plant: Plant, safe: Formula, i: int, j: int) -> None:
    """Widen the view to show a safe-set boundary on one drawn state when it lies within
    the view's width of the data."""
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    for case in cases(state_policy(plant), nnf(safe, True)):
        for row in case.rows:
            coef = dict(row.x)
            if len(coef) != 1:
                continue
            ((k, a),) = coef.items()
            v = -float(row.const) / float(a)
            if k == i and x0 - (x1 - x0) <= v <= x1 + (x1 - x0):
                x0, x1 = min(x0, v - 0.05 * (x1 - x0)), max(x1, v + 0.05 * (x1 - x0))
            if k == j and y0 - (y1 - y0) <= v <= y1 + (y1 - y0):
                y0, y1 = min(y0, v - 0.05 * (y1 - y0)), max(y1, v + 0.05 * (y1 - y0))
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)


def _safe_lines(ax: Axes, plant: Plant, safe: Formula, i: int, j: int) -> None:
    """The boundaries of the safe set's constraints that involve only the two states drawn
    (the unsafe side hatched)."""
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    first = True
    for case in cases(state_policy(plant), nnf(safe, True)):
        for row in case.rows:
            coef = dict(row.x)
            if not coef or set(coef) - {i, j}:
                continue
            a, b, c = float(coef.get(i, 0)), float(coef.get(j, 0)), float(row.const)
            xs = np.linspace(x0, x1, 2)
            label = "safe set boundary" if first else None
            first = False
            if abs(b) > 1e-12:  # unsafe: a x + b y + c <= 0 (or <)
                ys = -(a * xs + c) / b
                ax.plot(xs, ys, "--", color="tab:orange", lw=1.5, label=label)
                edge = y0 if b > 0 else y1
                ax.fill_between(xs, ys, edge, color="tab:orange", alpha=0.12)
            else:
                xv = -c / a
                ax.axvline(xv, ls="--", color="tab:orange", lw=1.5, label=label)
                ax.axvspan(
                    *(sorted((xv, x0 if a > 0 else x1))),
                    color="tab:orange",
                    alpha=0.12,
                )
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
