"""SUMO networks of the scenarios, built with netconvert once and cached by their content.

A network is written as plain nodes/edges XML and converted by the ``netconvert`` console
script of the eclipse-sumo wheel. The .net.xml lands in ``$ICCT_SUMO_CACHE`` (default
``~/.cache/icct/sumo``) under a hash of its inputs, so a second use costs nothing.

Geometry follows Flow: a ring is four arcs of L/4 between four nodes on a circle; the figure
eight is two 3/4 rings of radius r joined by four straight edges of length r that cross at
the centre. Every edge carries an explicit ``length`` (as Flow's do) so that lane lengths are
the scenario's lengths, not the polyline's chords; positions are nevertheless always taken
from the lane lengths SUMO reports (see ``simulation.LoopTopology``).
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

RESOLUTION = 40  # shape points per arc, as Flow's ``resolution``
CENTER_RADIUS = (2.9 + 3.3) / 2  # Flow's figure-eight junction radius for one lane


@dataclass(frozen=True)
class Network:
    """A built network file and, per loop, the edge cycle a vehicle drives round."""

    path: Path
    loops: dict[str, tuple[str, ...]]


@dataclass(frozen=True)
class _Edge:
    id: str
    start: str
    end: str
    length: float
    shape: tuple[tuple[float, float], ...]
    priority: int = 1


def cache_dir() -> Path:
    """Where built networks are kept: ``$ICCT_SUMO_CACHE`` or ``~/.cache/icct/sumo``."""
    return Path(os.environ.get("ICCT_SUMO_CACHE", Path.home() / ".cache" / "icct" / "sumo"))


def _arc(cx: float, cy: float, r: float, start: float, sweep: float) -> tuple:
    return tuple(
        (
            cx + r * math.cos(start + sweep * k / (RESOLUTION - 1)),
            cy + r * math.sin(start + sweep * k / (RESOLUTION - 1)),
        )
        for k in range(RESOLUTION)
    )


def _ring(prefix: str, length: float, y_offset: float) -> tuple[dict, list[_Edge]]:
    """Four nodes on a circle of circumference ``length`` and four counter-clockwise arcs."""
    r = length / (2 * math.pi)
    names = ("bottom", "right", "top", "left")
    nodes = {
        f"{prefix}{name}": (
            r * math.cos(-math.pi / 2 + k * math.pi / 2),
            y_offset + r * math.sin(-math.pi / 2 + k * math.pi / 2),
        )
        for k, name in enumerate(names)
    }
    edges = [
        _Edge(
            f"{prefix}{name}",
            f"{prefix}{name}",
            f"{prefix}{names[(k + 1) % 4]}",
            length / 4,
            _arc(0.0, y_offset, r, -math.pi / 2 + k * math.pi / 2, math.pi / 2),
        )
        for k, name in enumerate(names)
    ]
    return nodes, edges


def _nodes_xml(nodes: dict, radii: dict[str, float]) -> str:
    rows = "".join(
        f'  <node id="{name}" x="{x:.6f}" y="{y:.6f}" type="priority"'
        + (f' radius="{radii[name]}"' if name in radii else "")
        + "/>\n"
        for name, (x, y) in nodes.items()
    )
    return f"<nodes>\n{rows}</nodes>\n"


def _edges_xml(edges: list[_Edge], lanes: int, speed: float) -> str:
    rows = "".join(
        f'  <edge id="{e.id}" from="{e.start}" to="{e.end}" numLanes="{lanes}" '
        f'speed="{speed}" priority="{e.priority}" length="{e.length:.6f}" '
        f"shape={quoteattr(' '.join(f'{x:.6f},{y:.6f}' for x, y in e.shape))}/>\n"
        for e in edges
    )
    return f"<edges>\n{rows}</edges>\n"


def _netconvert() -> str:
    beside_python = Path(sys.executable).with_name("netconvert")
    found = str(beside_python) if beside_python.exists() else shutil.which("netconvert")
    if found is None:
        raise RuntimeError("netconvert not found: pip install eclipse-sumo==1.28.0")
    return found


def _connections_xml(loops: dict[str, tuple[str, ...]]) -> str:
    """Only the connections along each loop, so no turn at a crossing creates a false foe."""
    rows = "".join(
        f'  <connection from="{edges[k]}" to="{edges[(k + 1) % len(edges)]}"/>\n'
        for edges in loops.values()
        for k in range(len(edges))
    )
    return f"<connections>\n{rows}</connections>\n"


def _build(
    name: str,
    nodes: dict,
    edges: list[_Edge],
    loops: dict[str, tuple[str, ...]],
    lanes: int,
    speed: float,
    internal_links: bool,
    radii: dict[str, float] | None = None,
) -> Path:
    """Convert nodes/edges to ``<cache>/<name>-<hash>.net.xml`` unless it is already there."""
    nodes_xml, edges_xml = _nodes_xml(nodes, radii or {}), _edges_xml(edges, lanes, speed)
    connections_xml = _connections_xml(loops)
    key = hashlib.sha256(
        f"{nodes_xml}{edges_xml}{connections_xml}{internal_links}".encode()
    ).hexdigest()[:16]
    out = cache_dir() / f"{name}-{key}.net.xml"
    if out.exists():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    work = out.with_suffix(f".{os.getpid()}.tmp")
    work.mkdir(exist_ok=True)
    (work / "n.nod.xml").write_text(nodes_xml)
    (work / "e.edg.xml").write_text(edges_xml)
    (work / "c.con.xml").write_text(connections_xml)
    built = work / "net.xml"
    subprocess.run(
        [
            _netconvert(),
            "--node-files",
            str(work / "n.nod.xml"),
            "--edge-files",
            str(work / "e.edg.xml"),
            "--connection-files",
            str(work / "c.con.xml"),
            "--output-file",
            str(built),
            "--no-internal-links",
            str(not internal_links).lower(),
            "--no-turnarounds",
            "true",
            "--no-warnings",
            "true",
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    os.replace(built, out)  # atomic: concurrent builders of one key never see a partial file
    shutil.rmtree(work)
    return out


def rings(lengths: tuple[int, ...], lanes: int = 1, speed: float = 30.0) -> Network:
    """One network holding a separate ring per length (loop id ``ring<L>``), stacked apart.

    Several rings in one file let a reset switch ring length by placing the vehicles on
    another ring, without restarting SUMO.
    """
    nodes: dict = {}
    edges: list[_Edge] = []
    loops: dict[str, tuple[str, ...]] = {}
    y = 0.0
    for length in lengths:
        prefix = f"ring{length}_"
        radius = length / (2 * math.pi)
        y += radius + 20.0
        ring_nodes, ring_edges = _ring(prefix, float(length), y)
        y += radius
        nodes |= ring_nodes
        edges += ring_edges
        loops[f"ring{length}"] = tuple(e.id for e in ring_edges)
    name = f"rings{lengths[0]}-{lengths[-1]}x{len(lengths)}_{lanes}lane"
    return Network(_build(name, nodes, edges, loops, lanes, speed, internal_links=False), loops)


def figure_eight(radius: float = 30.0, speed: float = 30.0) -> Network:
    """Flow's figure eight: 3/4 rings round (r, r) and (−r, −r), crossing at the origin.

    The loop is bottom → top (north through the centre), the upper ring, right → left (west
    through the centre), the lower ring. Internal links are kept so the crossing is a real
    junction with right of way and collision checks.
    """
    r = radius
    nodes = {
        "center": (0.0, 0.0),
        "bottom": (0.0, -r),
        "top": (0.0, r),
        "right": (r, 0.0),
        "left": (-r, 0.0),
    }
    ring_length = 1.5 * math.pi * r
    edges = [
        _Edge("bottom", "bottom", "center", r, ((0.0, -r), (0.0, 0.0))),
        _Edge("top", "center", "top", r, ((0.0, 0.0), (0.0, r))),
        _Edge("upper_ring", "top", "right", ring_length, _arc(r, r, r, math.pi, -1.5 * math.pi)),
        _Edge("right", "right", "center", r, ((r, 0.0), (0.0, 0.0))),
        _Edge("left", "center", "left", r, ((0.0, 0.0), (-r, 0.0))),
        _Edge(
            "lower_ring", "left", "bottom", ring_length, _arc(-r, -r, r, math.pi / 2, 1.5 * math.pi)
        ),
    ]
    loops: dict[str, tuple[str, ...]] = {
        "figure_eight": ("bottom", "top", "upper_ring", "right", "left", "lower_ring")
    }
    path = _build(
        f"figure_eight_r{r:g}",
        nodes,
        edges,
        loops,
        1,
        speed,
        internal_links=True,
        radii={"center": CENTER_RADIUS},
    )
    return Network(path, loops)
