"""How a policy shows itself in Jupyter: its picture and a short summary, as HTML.

``Policy._repr_html_`` and ``Policy._repr_svg_`` call into here on first display. Every
text from the policy is escaped; the picture is the allowlisted SVG of ``picture``.
"""

from __future__ import annotations

import html

from export import ExportError, render, to_text
from icct.ir import Policy, digest, stats

from .picture import tree_svg


def policy_svg(policy: Policy) -> str | None:
    """Graphviz's SVG of the tree, or None when ``dot`` is missing or fails."""
    try:
        return render(policy, "svg").decode("utf-8")
    except ExportError:
        return None


def policy_html(policy: Policy) -> str:
    """The picture (or, without Graphviz, the rules in words), then the inputs with their
    declared domains, the outputs and the sha256."""
    esc = html.escape
    s = stats(policy)
    svg, _ = tree_svg(policy)
    body = svg if svg is not None else f"<pre>{esc(to_text(policy, 'paragraph'))}</pre>"
    inputs = "".join(
        f"<tr><td>{esc(i.name)}</td><td>{esc(i.unit)}</td><td>"
        f"{esc('-inf' if i.low is None else repr(i.low))} .. "
        f"{esc('inf' if i.high is None else repr(i.high))}</td></tr>"
        for i in policy.inputs
    )
    outs = (
        ", ".join(esc(a) for a in policy.actions or ())
        if policy.is_discrete
        else ", ".join(
            esc(o.name) + (f" [{esc(o.unit)}]" if o.unit else "") for o in policy.outputs
        )
    )
    what = "actions" if policy.is_discrete else "outputs"
    desc = f"<div>{esc(policy.description)}</div>" if policy.description else ""
    return (
        f"<div><b>{esc(policy.name)}</b>: depth {s.depth}, {s.leaves} leaves, "
        f'{s.splits} splits{desc}<div style="overflow-x:auto">{body}</div>'
        f"<table><tr><th>input</th><th>unit</th><th>declared domain</th></tr>{inputs}"
        f"</table><div>{what}: {outs}</div>"
        f"<div><small>sha256 <code>{digest(policy)}</code></small></div></div>"
    )
