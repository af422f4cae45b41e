"""The review report: one self-contained HTML file a review board can archive and sign off.

Everything is inline (CSS, the tree as SVG, plots as PNG data URIs) and the page's
Content-Security-Policy forbids loading anything, so it opens offline and shows the same
thing in ten years. Every text from the policy or property file (names, descriptions,
units, metadata) is HTML-escaped; the tree picture is rebuilt from an allowlist
(``icct.review.picture``).
"""

from __future__ import annotations

import base64
import datetime as dt
import html
import json
import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from export import to_text
from icct import __version__
from icct.ir import Policy, stats
from icct.ir.model import thaw

from . import plots
from .analysis import analyse, verdict_counts
from .picture import tree_svg

if TYPE_CHECKING:
    from icct.train.rollout import Trace
    from verify import PropertySet

MAX_JUMPS = 10

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Helvetica,Arial,sans-serif;margin:0;
color:#1d2530;background:#f6f7f9;line-height:1.45}
main{max-width:1180px;margin:0 auto;padding:24px 28px 60px;background:#fff}
h1{font-size:1.6em;margin:.2em 0}h2{font-size:1.2em;margin-top:2em;border-bottom:1px solid #dde;
padding-bottom:.2em}
table{border-collapse:collapse;margin:.6em 0;font-size:.92em;width:100%}
th,td{border:1px solid #d8dce3;padding:4px 8px;text-align:left;vertical-align:top}
th{background:#eef1f5}
code,.num{font-family:ui-monospace,"DejaVu Sans Mono",Menlo,monospace;font-size:.92em}
.badge{display:inline-block;padding:1px 8px;border-radius:9px;font-weight:600;font-size:.85em}
.proved,.safe{background:#d7f2dd;color:#145a26}.violated,.unsafe{background:#fbd9d6;color:#8a1c12}
.unknown{background:#fdf0c9;color:#6b5300}.vacuous{background:#e6e3f7;color:#3d2f86}
.meta{color:#555;font-size:.9em}.summary{display:flex;gap:14px;flex-wrap:wrap;margin:1em 0}
.card{border:1px solid #d8dce3;border-radius:8px;padding:10px 14px;min-width:150px}
.card b{display:block;font-size:1.5em}.picture{overflow-x:auto;border:1px solid #e3e6eb;
padding:6px}.picture svg{max-width:100%;height:auto}
.rules p{margin:.35em 0}img.plot{max-width:100%;border:1px solid #e3e6eb}
.note{color:#6b5300}footer{margin-top:3em;font-size:.85em;color:#555}
"""

CSP = "default-src 'none'; style-src 'unsafe-inline'; img-src data:"


def esc(value: Any) -> str:
    """Any value as HTML text (quotes escaped too, so it is safe in attributes)."""
    return html.escape(str(value), quote=True)


def num(x: float | None) -> str:
    """A double exactly (shortest round-trip decimal), or a dash for none."""
    return "–" if x is None else f'<span class="num">{esc(repr(float(x)))}</span>'


def _steps(horizon: int | None) -> str:
    return "forever (a forward-invariant set)" if horizon is None else f"{horizon} steps"


def _badge(status: str, vacuous: bool = False) -> str:
    label = f"{status} (vacuous)" if vacuous else status
    return f'<span class="badge {esc(status)}{" vacuous" if vacuous else ""}">{esc(label)}</span>'


def _named(policy: Policy, values: dict[str, float | None] | None) -> str:
    if values is None:
        return "–"
    units = {inp.name: inp.unit for inp in policy.inputs}
    units.update({out.name: out.unit for out in policy.outputs})
    return ", ".join(
        f"{esc(k)} = {num(v)}" + (f" {esc(units[k])}" if units.get(k) else "")
        for k, v in values.items()
    )


def _png(data: bytes, alt: str) -> str:
    return (
        f'<img class="plot" alt="{esc(alt)}" '
        f'src="data:image/png;base64,{base64.b64encode(data).decode("ascii")}">'
    )


@dataclass(frozen=True)
class ClosedLoop:
    """A closed-loop check to report: what was asked and the verifier's result."""

    plant: str
    init: str
    safe: str
    horizon: int | None  # None: forever
    state: Sequence[str]
    result: Any  # verify.ClosedLoopResult


def _header(policy: Policy, sha: str, source: str | None, when: dt.datetime) -> str:
    s = stats(policy)
    desc = f"<p>{esc(policy.description)}</p>" if policy.description else ""
    src = f"<tr><th>file</th><td><code>{esc(source)}</code></td></tr>" if source else ""
    meta = ""
    if policy.metadata:
        meta = (
            f"<tr><th>metadata</th><td><code>"
            f"{esc(json.dumps(thaw(policy.metadata), ensure_ascii=False))}"
            "</code></td></tr>"
        )
    kind = (
        f"discrete, actions: {', '.join(policy.actions or ())}"
        if policy.is_discrete
        else "continuous outputs"
    )
    return f"""<h1>Review report: {esc(policy.name)}</h1>{desc}
<table><tr><th>sha256 of the IR</th><td><code id="sha256">{esc(sha)}</code></td></tr>{src}
<tr><th>size</th><td>depth {s.depth}, {s.leaves} leaves, {s.splits} splits,
{s.active_parameters} active parameters ({esc(kind)})</td></tr>{meta}
<tr><th>generated</th><td>{esc(when.isoformat(timespec="seconds"))} by icct {esc(__version__)}
</td></tr></table>"""


def _interface(policy: Policy) -> str:
    rows = "".join(
        f"<tr><td>{esc(i.name)}</td><td>{esc(i.unit)}</td><td>{num(i.low)} .. {num(i.high)}"
        f"</td><td>{esc(i.role)}</td><td>{esc(i.description or '')}</td></tr>"
        for i in policy.inputs
    )
    out = ""
    if not policy.is_discrete:
        out_rows = "".join(
            f"<tr><td>{esc(o.name)}</td><td>{esc(o.unit)}</td><td>{esc(o.transform.kind)}"
            + (
                ""
                if o.transform.kind == "identity"
                else f" [{num(o.transform.low)}, {num(o.transform.high)}]"
            )
            + f"</td><td>{esc(o.description or '')}</td></tr>"
            for o in policy.outputs
        )
        out = (
            "<table><tr><th>output</th><th>unit</th><th>deployed transform</th>"
            f"<th>description</th></tr>{out_rows}</table>"
        )
    return (
        "<h2>Inputs and outputs</h2><table><tr><th>input</th><th>unit</th>"
        "<th>declared domain (closed)</th><th>role</th><th>description</th></tr>"
        f"{rows}</table>{out}"
    )


def _summary(doc: dict[str, Any], closed: ClosedLoop | None, trace: Trace | None) -> str:
    c = verdict_counts(doc)
    cards = [
        f'<div class="card"><b>{len(doc["properties"])}</b>properties</div>',
        f'<div class="card"><b>{c["proved"]}</b>{_badge("proved")}'
        + (f" ({c['vacuous']} vacuous)" if c["vacuous"] else "")
        + "</div>",
        f'<div class="card"><b>{c["violated"]}</b>{_badge("violated")}</div>',
        f'<div class="card"><b>{c["unknown"]}</b>{_badge("unknown")}</div>',
    ]
    if closed is not None:
        cards.append(
            f'<div class="card"><b>{_badge(closed.result.status)}</b>closed loop, '
            f"{_steps(closed.horizon)}</div>"
        )
    if trace is not None:
        share = trace.summary()["share_inside_domain"]
        cards.append(
            f'<div class="card"><b>{share:.1%}</b>of visited states inside the '
            "declared domain</div>"
        )
    return f'<div class="summary">{"".join(cards)}</div>'


def _picture(policy: Policy) -> str:
    svg, why = tree_svg(policy)
    body = (
        f'<div class="picture">{svg}</div>'
        if svg is not None
        else f'<p class="note">No picture: {esc(why)}</p>'
    )
    return f"<h2>The tree</h2>{body}"


def _rules(policy: Policy) -> str:
    text = to_text(policy, "paragraph")
    paras = "".join(f"<p>{esc(p)}</p>" for p in text.split("\n\n") if p.strip())
    return f'<h2>The rules, in words</h2><div class="rules">{paras}</div>'


def _bounds(policy: Policy, doc: dict[str, Any]) -> str:
    if policy.is_discrete:
        rows = "".join(
            f"<tr><td>{esc(a)}</td><td>{'yes' if b['reachable'] else 'never'}</td>"
            f"<td>{_named(policy, b['witness'])}</td>"
            f"<td>{'–' if b['leaf'] is None else b['leaf']}</td></tr>"
            for a, b in doc["bounds"].items()
        )
        return (
            "<h2>Actions over the declared domain (exact)</h2><table><tr><th>action</th>"
            f"<th>taken</th><th>for example at</th><th>leaf</th></tr>{rows}</table>"
        )
    rows = ""
    for name, b in doc["bounds"].items():
        unit = esc(policy.outputs[policy.output_names.index(name)].unit)
        for label in ("min", "max"):
            note = (
                " (next to an open end: a limit in real arithmetic)"
                if b[f"{label}_open_end"]
                else ""
            )
            rows += (
                f"<tr><td>{esc(name)}</td><td>{label}</td><td>{num(b[label])} {unit}</td>"
                f"<td>{_named(policy, b['arg' + label])}{esc(note)}</td>"
                f"<td>{b[label + '_leaf']}</td></tr>"
            )
    first: dict[str, Any] = next(iter(doc["bounds"].values()), {})
    method = first.get("method", "")
    return (
        f"<h2>Output bounds over the declared domain ({esc(method)})</h2>"
        "<table><tr><th>output</th><th></th><th>value</th><th>attained at</th>"
        f"<th>leaf</th></tr>{rows}</table>"
    )


def _properties(policy: Policy, doc: dict[str, Any], props: PropertySet | None) -> str:
    if props is None:
        return (
            '<h2>Properties</h2><p class="note">No property file was given: nothing '
            "was verified beyond the bounds and jumps.</p>"
        )
    texts = {p.name: p for p in props.properties}
    rows = ""
    for r in doc["properties"]:
        p = texts.get(r["name"])
        what = ""
        if p is not None:
            what = (
                f"<div>assume <code>{esc(p.assume_text)}</code></div>"
                f"<div>guarantee <code>{esc(p.guarantee_text)}</code></div>"
            )
            if p.description:
                what += f'<div class="meta">{esc(p.description)}</div>'
        cex = "–"
        if r["counterexample"] is not None:
            cex = _named(policy, r["counterexample"])
            if r.get("action") is not None:
                cex += f"<br>action = {esc(r['action'])}"
            elif isinstance(r.get("outputs"), dict):
                cex += f"<br>{_named(policy, r['outputs'])}"
            if r.get("leaf") is not None:
                cex += f" (leaf {esc(r['leaf'])})"
        reason = f'<div class="meta">{esc(r["reason"])}</div>' if r.get("reason") else ""
        rows += (
            f'<tr class="property"><td>{esc(r["name"])}{what}</td>'
            f"<td>{_badge(r['status'], bool(r.get('vacuous')))}{reason}</td>"
            f"<td>{esc(r['method'])}</td><td>{r['seconds'] * 1000:.1f} ms</td>"
            f"<td>{cex}</td></tr>"
        )
    domain = ""
    if props.domain:
        domain = (
            "<p>Checked on the declared domain narrowed to "
            + ", ".join(f"{num(lo)} ≤ {esc(n)} ≤ {num(hi)}" for n, (lo, hi) in props.domain.items())
            + ".</p>"
        )
    src = f" from <code>{esc(props.source)}</code>" if props.source else ""
    return (
        f"<h2>Properties{src}</h2>{domain}<table><tr><th>property</th><th>verdict</th>"
        "<th>method</th><th>time</th><th>counterexample (replayed on the reference "
        f"evaluator)</th></tr>{rows}</table>"
    )


def _switching(policy: Policy, doc: dict[str, Any]) -> str:
    if policy.is_discrete:
        return ""
    jumps = doc["switching"]
    if not jumps:
        return "<h2>Switching</h2><p>The policy is one leaf: no jumps.</p>"
    rows = "".join(
        f"<tr><td>{esc(j['output'])}</td><td>{num(j['jump'])}"
        + ("" if j["exact"] else f" (bound {num(j['bound'])})")
        + f"</td><td>{j['low_leaf']} → {j['high_leaf']}</td><td>{esc(j['feature'])} crosses "
        f"{num(j['at'])}</td><td>{_named(policy, j['witness'])}</td></tr>"
        for j in jumps[:MAX_JUMPS]
    )
    more = (
        f"<p>{len(jumps) - MAX_JUMPS} smaller jumps not shown.</p>"
        if len(jumps) > MAX_JUMPS
        else ""
    )
    return (
        "<h2>Switching: largest output jumps between neighbouring leaves</h2>"
        "<table><tr><th>output</th><th>jump</th><th>leaves</th><th>where</th>"
        f"<th>at</th></tr>{rows}</table>{more}"
    )


def _maps(policy: Policy, doc: dict[str, Any], axes: tuple[str, str] | None) -> str:
    if len(policy.inputs) < 2:
        return ""
    x, y = axes or plots.default_axes(policy)
    marks = [
        plots.Mark(r["name"], [r["counterexample"][n] or 0.0 for n in policy.input_names])
        for r in doc["properties"]
        if r["counterexample"] is not None
    ]
    outputs: list[str | None] = [None] if policy.is_discrete else list(policy.output_names)
    imgs = "".join(
        _png(
            plots.png(plots.output_map(policy, x, y, output=o, marks=marks)),
            f"deployed {o or 'action'} over {x} and {y}",
        )
        for o in outputs
    )
    return (
        f"<h2>What the controller deploys over {esc(x)} and {esc(y)}</h2>"
        "<p>Other inputs held at the middle of their domain; white rectangles are the "
        "exact leaf regions of this slice; red crosses are counterexamples (projected: "
        f"their other inputs may differ).</p>{imgs}"
    )


def _closed_loop(closed: ClosedLoop | None) -> str:
    if closed is None:
        return ""
    r = closed.result
    rows = (
        f"<tr><th>plant</th><td><code>{esc(closed.plant)}</code></td></tr>"
        f"<tr><th>initial states</th><td><code>{esc(closed.init)}</code></td></tr>"
        f"<tr><th>safe set</th><td><code>{esc(closed.safe)}</code></td></tr>"
        f"<tr><th>horizon</th><td>{_steps(closed.horizon)}</td></tr>"
        f"<tr><th>verdict</th><td>{_badge(r.status)}</td></tr>"
        f"<tr><th>method</th><td>{esc(r.method)}</td></tr>"
        f"<tr><th>time</th><td>{r.seconds:.3g} s</td></tr>"
    )
    if r.reason:
        label = "why" if r.status == "unknown" else "note"
        rows += f"<tr><th>{label}</th><td>{esc(r.reason)}</td></tr>"
    traj = ""
    if r.trajectory is not None:
        head = "".join(f"<th>{esc(s)}</th>" for s in closed.state)
        body = "".join(
            f"<tr><td>{k}</td>" + "".join(f"<td>{num(v)}</td>" for v in x) + "</tr>"
            for k, x in enumerate(r.trajectory.tolist())
        )
        traj = (
            f"<p>Trajectory (replayed in float64):</p><table><tr><th>step</th>{head}</tr>"
            f"{body}</table>"
        )
    return f"<h2>Closed loop</h2><table>{rows}</table>{traj}"


def _rollout(trace: Trace | None) -> str:
    if trace is None:
        return ""
    s = trace.summary()
    returns = s["returns"]
    rows = "".join(
        f"<tr><td>{k}</td><td>{trace.seed + k}</td><td>{num(r)}</td></tr>"
        for k, r in enumerate(returns)
    )
    cover = "".join(
        f"<tr><td>{esc(leaf)}</td><td>{n}</td><td>{n / max(s['steps'], 1):.1%}</td></tr>"
        for leaf, n in s["leaf_visits"].items()
    )
    stat = (
        f"min {num(min(returns))}, median {num(statistics.median(returns))}, "
        f"max {num(max(returns))}"
    )
    return f"""<h2>Rollouts in {esc(trace.env_id)}</h2>
<p>{s["episodes"]} episodes (reset seeds {trace.seed}..{trace.seed + s["episodes"] - 1}),
{s["steps"]} steps driven by the reference evaluator. Return: {stat}.
<b>{s["share_inside_domain"]:.1%}</b> of the visited states lay inside the declared domain
({s["steps_outside_domain"]} outside: there no verified property covers the controller).
{s["leaves_visited"]} of {s["leaves"]} leaves were used.</p>
<table><tr><th>episode</th><th>seed</th><th>return</th></tr>{rows}</table>
<table><tr><th>leaf</th><th>steps</th><th>share</th></tr>{cover}</table>
{_png(plots.png(plots.trace_plot(trace)), "rollout trace")}"""


def build_report(
    policy: Policy,
    *,
    properties: PropertySet | None = None,
    analysis: dict[str, Any] | None = None,
    source: str | None = None,
    closed_loop: ClosedLoop | None = None,
    trace: Trace | None = None,
    axes: tuple[str, str] | None = None,
    when: dt.datetime | None = None,
) -> str:
    """The report as one HTML document. ``analysis`` is ``analyse(policy, properties)``
    when the caller has it already."""
    doc = analysis if analysis is not None else analyse(policy, properties)
    when = when or dt.datetime.now(dt.UTC)
    sha = doc["sha256"]
    parts = [
        _header(policy, sha, source, when),
        _summary(doc, closed_loop, trace),
        _picture(policy),
        _rules(policy),
        _interface(policy),
        _properties(policy, doc, properties),
        _bounds(policy, doc),
        _switching(policy, doc),
        _maps(policy, doc, axes),
        _closed_loop(closed_loop),
        _rollout(trace),
    ]
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="{CSP}">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>Review report: {esc(policy.name)}</title>
<style>{CSS}</style></head>
<body><main>
{"".join(parts)}
<footer>icct {esc(__version__)} · policy sha256 <code>{esc(sha)}</code> ·
generated {esc(when.isoformat(timespec="seconds"))}</footer>
</main></body></html>
"""
