"""The tree picture as inline SVG that is safe to put in a page.

``export.render`` draws the tree with Graphviz; this module parses that SVG and writes it
anew from an allowlist of elements and attributes (no scripts, event handlers, links,
styles, comments or namespaces), so nothing from the policy file can become markup: names
reach the page only as escaped text. Each node's group carries ``data-node="<IR node id>"``
and the class ``split`` or ``leaf`` for the studio's clicks.
"""

from __future__ import annotations

import html.entities
import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence

from export import ExportError, render
from icct.ir import Policy, Split

_ELEMENTS = frozenset({"svg", "g", "title", "polygon", "polyline", "path", "ellipse", "text"})
_ATTRIBUTES = frozenset(
    {
        "width",
        "height",
        "viewBox",
        "transform",
        "class",
        "fill",
        "stroke",
        "stroke-width",
        "stroke-dasharray",
        "points",
        "d",
        "cx",
        "cy",
        "rx",
        "ry",
        "x",
        "y",
        "text-anchor",
        "font-family",
        "font-size",
        "font-weight",
        "font-style",
        "fill-opacity",
        "stroke-opacity",
    }
)
_XML_ENTITIES = frozenset({"amp", "lt", "gt", "quot", "apos"})
_ENTITY = re.compile(r"&([A-Za-z][A-Za-z0-9]*);")
_NODE_TITLE = re.compile(r"n(\d+)")


def _numeric_entities(text: str) -> str:
    """HTML named entities Graphviz passes through, as numeric ones XML knows."""

    def sub(m: re.Match[str]) -> str:
        name = m.group(1)
        if name in _XML_ENTITIES:
            return m.group(0)
        code = html.entities.name2codepoint.get(name)
        return f"&#{code};" if code is not None else f"&amp;{name};"

    return _ENTITY.sub(sub, text)


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _copy(src: ET.Element, policy: Policy) -> ET.Element | None:
    tag = _local(src.tag)
    if tag not in _ELEMENTS:
        return None
    out = ET.Element(
        tag, {k: v for k, v in src.attrib.items() if "}" not in k and k in _ATTRIBUTES}
    )
    out.text = src.text
    for child in src:
        copied = _copy(child, policy)
        if copied is not None:
            copied.tail = child.tail
            out.append(copied)
    if tag == "g" and src.get("class") == "node":
        title = next((c for c in src if _local(c.tag) == "title"), None)
        m = _NODE_TITLE.fullmatch((title.text or "") if title is not None else "")
        if m is not None and int(m.group(1)) < len(policy.nodes):
            node_id = int(m.group(1))
            out.set("data-node", str(node_id))
            kind = "split" if isinstance(policy.nodes[node_id], Split) else "leaf"
            out.set("class", f"node {kind}")
    return out


def clean_svg(svg: bytes | str, policy: Policy) -> str:
    """Graphviz's SVG rewritten from the allowlist, without prolog or namespaces."""
    text = svg.decode("utf-8") if isinstance(svg, bytes) else svg
    text = re.sub(r"<!DOCTYPE[^>]*>", "", text, count=1)
    root = ET.fromstring(_numeric_entities(text))
    clean = _copy(root, policy)
    if clean is None:
        raise ExportError("the picture is not an SVG document")
    clean.set("role", "img")
    return ET.tostring(clean, encoding="unicode", method="xml")


def tree_svg(
    policy: Policy, highlight: Sequence[float] | None = None
) -> tuple[str | None, str | None]:
    """The safe inline SVG of the tree and None, or None and why there is no picture
    (Graphviz's ``dot`` is missing or failed)."""
    try:
        return clean_svg(render(policy, "svg", highlight=highlight), policy), None
    except ExportError as exc:
        return None, str(exc)
