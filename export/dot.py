"""Graphviz pictures of a policy: DOT text, and SVG/PNG through the ``dot`` program.

Splits read "name ≤ threshold unit" (the IR's operator), the edge to the true child is
"yes" and the other "no"; leaves show their controller equations ("force = 2.1·pole_angle
+ 0.2", the transform noted) or, for discrete policies, the top actions with their
probabilities. Node ids are ``n<IR node id>``, so they are stable. Thresholds follow the
rule of ``export.numbers``. ``highlight`` (an input vector) colours the path it takes and
the leaf it reaches, and the caption states the input and what the policy deploys. Nodes
no input of the declared domain reaches (``icct.ir.reachable``) are drawn grey and dashed,
with the edges into them, and the caption counts the leaves reached apart from the others.
Pictures are refused past ``MAX_PICTURE_NODES`` nodes: Graphviz's layout time grows much
faster than the tree (a complete tree of 1,023 nodes takes about 2 s here, 4,095 nodes 28 s).
"""

from __future__ import annotations

from collections.abc import Sequence

import graphviz

from icct.display import name_text, unit_text
from icct.ir import CategoricalLeaf, Policy, Split, evaluate, in_domain, path, reachable

from .errors import ExportError
from .numbers import Numbers
from .plan import argmax
from .text import consequences

FORMATS = ("svg", "png")
PATH_COLOUR = "#c0392b"
LEAF_FILL = "#f4f6f8"
HIT_FILL = "#fde2dc"
DEAD_COLOUR = "#a0a0a0"
DEAD_FILL = "#fafafa"
TOP_ACTIONS = 3
MAX_PICTURE_NODES = 1023  # a complete tree of 512 leaves


def _q(text: str) -> str:
    """A DOT quoted string showing ``text`` literally: quotes and backslashes escaped, and
    every character that is not printable shown as an escape, never a line break."""
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ch.isprintable():
            out.append(ch)
        elif ord(ch) < 0x10000:
            out.append(f"\\\\u{ord(ch):04x}")
        else:
            out.append(f"\\\\U{ord(ch):08x}")
    return '"' + "".join(out) + '"'


def _label(lines: Sequence[str]) -> str:
    """Lines joined by DOT's centred line break ``\\n`` (each line already quoted-safe)."""
    return '"' + "\\n".join(_q(line)[1:-1] for line in lines) + '"'


def _split_label(policy: Policy, node: Split, numbers: Numbers) -> list[str]:
    inp = policy.inputs[node.feature]
    op = "≤" if node.op == "<=" else "<"
    t = numbers.boundary(node.feature, node.threshold, le=node.op == "<=")
    unit = f" {unit_text(inp.unit)}" if inp.unit else ""
    return [f"{name_text(inp.name)} {op} {t}{unit}"]


def _leaf_label(policy: Policy, i: int, numbers: Numbers) -> list[str]:
    node = policy.nodes[i]
    lines = [f"leaf {i}"]
    if isinstance(node, CategoricalLeaf):
        assert policy.actions is not None
        best = argmax(node.probs)
        order = sorted(range(len(node.probs)), key=lambda k: (k != best, -node.probs[k], k))
        for k in order[:TOP_ACTIONS]:
            if k == best or node.probs[k] > 0:
                lines.append(f"{name_text(policy.actions[k])}: {numbers.value(node.probs[k])}")
        return lines
    for phrase in consequences(policy, i, numbers):
        for how in (", squashed by tanh into ", ", clipped to "):
            head, sep, tail = phrase.rpartition(how)
            if sep:
                lines += [head, f"({how[2:]}{tail})"]
                break
        else:
            lines.append(phrase)
    return lines


def to_dot(
    policy: Policy, *, precision: int | str | None = 4, highlight: Sequence[float] | None = None
) -> str:
    """DOT text for ``policy``. ``precision``: significant digits of the numbers
    (``"exact"`` or ``None``: exact); thresholds get more digits whenever fewer would
    misstate a decision (see ``export.numbers``). ``highlight``: one input vector whose
    path and leaf are coloured."""
    numbers = Numbers(policy, precision)
    visited: set[int] = set()
    caption = [f"policy {name_text(policy.name)}"]
    if highlight is not None:
        try:
            visited = set(path(policy, list(highlight)))
        except Exception as exc:  # IRError: wrong length or not numbers
            raise ExportError(f"highlight: {exc}") from None
        x = [float(v) for v in highlight]
        shown = ", ".join(
            f"{name_text(inp.name)}={numbers.value(v)}"
            for inp, v in zip(policy.inputs, x, strict=True)
        )
        result = evaluate(policy, x)
        if policy.is_discrete:
            assert policy.actions is not None
            got = f"action {name_text(policy.actions[int(result)])}"
        else:
            got = ", ".join(
                f"{name_text(o.name)} = {numbers.value(float(v))}"
                for o, v in zip(policy.outputs, result, strict=True)
            )
        note = "" if in_domain(policy, x) else " (outside the declared domain)"
        caption.append(f"highlighted input: {shown}{note}")
        caption.append(f"deployed: {got}")
    live = reachable(policy)
    leaves = policy.leaf_ids()
    dead_leaves = [i for i in leaves if i not in live]
    if dead_leaves:
        caption.append(
            f"{len(leaves) - len(dead_leaves)} of {len(leaves)} leaves are reached "
            f"from the declared domain; grey: never reached "
            f"(leaf {', '.join(map(str, dead_leaves))})"
        )
    dead = f', color="{DEAD_COLOUR}", fontcolor="{DEAD_COLOUR}"'
    lines = [
        f"digraph {_q(policy.name)} {{",
        f'  graph [label={_label(caption)}, labelloc=t, fontname="Helvetica"];',
        '  node [shape=box, style="rounded", fontname="Helvetica", fontsize=11];',
        '  edge [fontname="Helvetica", fontsize=10];',
    ]
    for i, node in enumerate(policy.nodes):
        on = i in visited
        if isinstance(node, Split):
            attrs = f"label={_label(_split_label(policy, node, numbers))}"
            if i not in live:
                attrs += f', style="rounded,dashed"{dead}'
        else:
            label = _leaf_label(policy, i, numbers)
            if i not in live:
                label[0] += " (never reached)"
            fill = HIT_FILL if on else LEAF_FILL if i in live else DEAD_FILL
            style = "rounded,filled" if i in live else "rounded,filled,dashed"
            attrs = f'label={_label(label)}, style="{style}", fillcolor="{fill}"'
            if i not in live:
                attrs += dead
        if on:
            attrs += f', color="{PATH_COLOUR}", penwidth={2 if isinstance(node, Split) else 2.5}'
        lines.append(f"  n{i} [{attrs}];")
    for i, node in enumerate(policy.nodes):
        if isinstance(node, Split):
            for child, word in ((node.true, "yes"), (node.false, "no")):
                extra = ""
                if i in visited and child in visited:
                    extra = f', color="{PATH_COLOUR}", fontcolor="{PATH_COLOUR}", penwidth=2'
                elif child not in live:
                    extra = f', style="dashed"{dead}'
                lines.append(f'  n{i} -> n{child} [label="{word}"{extra}];')
    lines.append("}")
    return "\n".join(lines) + "\n"


def render(
    policy: Policy,
    fmt: str = "svg",
    *,
    precision: int | str | None = 4,
    highlight: Sequence[float] | None = None,
) -> bytes:
    """The picture as SVG or PNG bytes, drawn by Graphviz's ``dot`` program.

    ExportError when ``dot`` is not installed (it names the package to install) or fails.
    """
    if fmt not in FORMATS:
        raise ExportError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if len(policy.nodes) > MAX_PICTURE_NODES:
        raise ExportError(
            f"the policy has {len(policy.nodes):,} nodes; pictures stop at "
            f"{MAX_PICTURE_NODES:,} (Graphviz would take minutes): prune it "
            "to a narrower domain first, or write it as text (paragraph, "
            "rules, markdown) or as dot source"
        )
    source = to_dot(policy, precision=precision, highlight=highlight)
    try:
        return graphviz.Source(source).pipe(format=fmt, engine="dot")
    except graphviz.ExecutableNotFound:
        raise ExportError(
            "Graphviz's 'dot' program was not found on PATH; install Graphviz "
            "(Debian/Ubuntu: sudo apt-get install graphviz; macOS: brew "
            "install graphviz) or use the dot/text formats"
        ) from None
    except graphviz.CalledProcessError as exc:
        detail = (exc.stderr or b"").decode("utf-8", "replace").strip().splitlines()
        last = detail[-1].removeprefix("Error: ") if detail else str(exc)
        raise ExportError(f"Graphviz's dot failed: {last}") from None  # not "error: Error:"
