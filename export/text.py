"""Plain-language forms of a policy: the paragraph of chapter 7.13, a rules listing, Markdown.

One rule per reachable leaf, in node order: the conditions are the leaf's exact input box
(``icct.ir.leaf_boxes``) with the bounds on one input merged into one range and the ends
implied by the declared domain left out; the consequence is the leaf's controller. Numbers
follow the threshold rule of ``export.numbers``.

The paragraph form is regular enough to be read back by a program. After a header
(paragraphs not starting with ``If`` or ``In every case``), every rule is one paragraph::

    If <condition> and <condition>, then <consequence>.
    In every case, <consequence>.

A condition is ``NAME OP NUMBER [UNIT]`` or ``NUMBER OP NAME OP NUMBER [UNIT]`` with OP one
of ``≤ < ≥ >``; NAME and UNIT are written bare when they are plain words, else as JSON
strings. Rules hold for inputs in the declared domain (stated in the header).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from icct.display import free_text, name_text, unit_text
from icct.ir import Box, CategoricalLeaf, Interval, Policy, declared_domain, leaf_boxes

from .errors import ExportError
from .numbers import Numbers
from .plan import argmax, deployed, leaf_terms

STYLES = ("paragraph", "rules", "markdown")


@dataclass(frozen=True)
class Condition:
    """Bounds on one input from a leaf box; None where the domain already implies them."""

    feature: int
    low: str | None
    low_closed: bool
    high: str | None
    high_closed: bool


@dataclass(frozen=True)
class Rule:
    leaf: int
    conditions: tuple[Condition, ...]
    consequences: tuple[str, ...]


def conditions(policy: Policy, box: Box, numbers: Numbers) -> tuple[Condition, ...]:
    """The non-implied bounds of ``box`` against the declared domain, in input order."""
    domain = declared_domain(policy)
    result = []
    for i, (iv, dom) in enumerate(zip(box, domain, strict=True)):
        low = high = None
        if (iv.low, iv.low_closed) != (dom.low, dom.low_closed):
            low = numbers.boundary(i, iv.low, le=not iv.low_closed)
        if (iv.high, iv.high_closed) != (dom.high, dom.high_closed):
            high = numbers.boundary(i, iv.high, le=iv.high_closed)
        if low is not None or high is not None:
            result.append(Condition(i, low, iv.low_closed, high, iv.high_closed))
    return tuple(result)


def _expression(
    policy: Policy, bias: float, terms: tuple[tuple[int, float], ...], numbers: Numbers, times: str
) -> str:
    """``8.5·pole_angle - 1.9·pole_angular_velocity + 0.4``: terms in order, bias last."""
    parts: list[str] = []
    for f, c in terms:
        body = f"{numbers.value(abs(c))}{times}{name_text(policy.inputs[f].name)}"
        parts.append(
            ("-" if c < 0 else "") + body if not parts else f"{'-' if c < 0 else '+'} {body}"
        )
    if not parts:
        parts.append(numbers.value(bias))
    elif bias != 0:
        parts.append(f"{'-' if bias < 0 else '+'} {numbers.value(abs(bias))}")
    return " ".join(parts)


def consequences(policy: Policy, leaf: int, numbers: Numbers, times: str = "·") -> tuple[str, ...]:
    """What the controller deploys at ``leaf``, one phrase per output (or the action)."""
    node = policy.nodes[leaf]
    if isinstance(node, CategoricalLeaf):
        assert policy.actions is not None
        k = argmax(node.probs)
        return (
            f"the action is {name_text(policy.actions[k])} "
            f"(probability {numbers.value(node.probs[k])})",
        )
    phrases = []
    for j, (bias, terms) in enumerate(leaf_terms(policy, leaf)):
        out = policy.outputs[j]
        unit = f" {unit_text(out.unit)}" if out.unit else ""
        name = name_text(out.name)
        if not terms:
            phrases.append(f"{name} = {numbers.value(deployed(policy, j, bias))}{unit}")
            continue
        expr = _expression(policy, bias, terms, numbers, times)
        t = out.transform
        if t.kind == "identity":
            phrases.append(f"{name} = {expr}{unit}")
        else:
            assert t.low is not None and t.high is not None
            how = "clipped to" if t.kind == "clip" else "squashed by tanh into"
            phrases.append(
                f"{name} = {expr}, {how} [{numbers.value(t.low)}, {numbers.value(t.high)}]{unit}"
            )
    return tuple(phrases)


def rules(policy: Policy, precision: int | str | None = 4, times: str = "·") -> list[Rule]:
    """One rule per leaf some domain input reaches, in node order."""
    numbers = Numbers(policy, precision)
    return [
        Rule(leaf, conditions(policy, box, numbers), consequences(policy, leaf, numbers, times))
        for leaf, box in leaf_boxes(policy).items()
    ]


def condition_text(
    policy: Policy, c: Condition, le: str = "≤", ge: str = "≥", with_unit: bool = True
) -> str:
    inp = policy.inputs[c.feature]
    name = name_text(inp.name)
    unit = f" {unit_text(inp.unit)}" if inp.unit and with_unit else ""
    if c.low is not None and c.high is not None:
        return (
            f"{c.low} {le if c.low_closed else '<'} {name} "
            f"{le if c.high_closed else '<'} {c.high}{unit}"
        )
    if c.low is not None:
        return f"{name} {ge if c.low_closed else '>'} {c.low}{unit}"
    return f"{name} {le if c.high_closed else '<'} {c.high}{unit}"


def _domain_text(policy: Policy, numbers: Numbers, le: str = "≤") -> list[str]:
    parts = []
    for i, (inp, iv) in enumerate(zip(policy.inputs, declared_domain(policy), strict=True)):
        c = Condition(
            i,
            None if math.isinf(iv.low) else numbers.boundary(i, iv.low, le=False),
            True,
            None if math.isinf(iv.high) else numbers.boundary(i, iv.high, le=True),
            True,
        )
        if c.low is None and c.high is None:
            parts.append(f"{name_text(inp.name)} unbounded")
        else:
            parts.append(condition_text(policy, c, le=le, ge="≥" if le == "≤" else ">="))
    return parts


def _sentence(policy: Policy, rule: Rule) -> str:
    then = "; ".join(rule.consequences)
    if not rule.conditions:
        return f"In every case, {then}."
    conds = " and ".join(condition_text(policy, c) for c in rule.conditions)
    return f"If {conds}, then {then}."


def unreached(policy: Policy, found: list[Rule]) -> str:
    """`` Leaf 8 is never reached (no rule).`` for the leaves without a rule, or ``""``."""
    have = {r.leaf for r in found}
    dead = [str(i) for i in policy.leaf_ids() if i not in have]
    if not dead:
        return ""
    if len(dead) == 1:
        return f" Leaf {dead[0]} is never reached (no rule)."
    return f" Leaves {', '.join(dead)} are never reached (no rules)."


def _header(policy: Policy, numbers: Numbers, found: list[Rule]) -> list[str]:
    lines = [
        f"Policy {name_text(policy.name)}"
        + (f": {free_text(policy.description)}" if policy.description else ".")
    ]
    lines.append(
        "Every input is taken to lie in its declared domain: "
        + ", ".join(_domain_text(policy, numbers))
        + "."
    )
    what = "action" if policy.is_discrete else "outputs"
    count = len(found)
    rules = "There is 1 rule" if count == 1 else f"There are {count} rules"
    lines.append(
        f"{rules}, one per leaf that inputs in the domain reach; exactly one of them "
        f"applies to each input in the domain and gives the deployed {what}."
        + unreached(policy, found)
    )
    if any(o.transform.kind == "tanh_affine" for o in policy.outputs):
        lines.append('"u, squashed by tanh into [a, b]" means a + (tanh(u) + 1)·(b - a)/2.')
    return lines


def to_text(policy: Policy, style: str = "paragraph", *, precision: int | str | None = 4) -> str:
    """The policy as text: ``"paragraph"`` (chapter 7.13: a header, then one paragraph
    "If <conditions>, then <outputs>." per reachable leaf), ``"rules"`` (one line per leaf)
    or ``"markdown"``. ``precision``: significant digits (``"exact"`` or ``None``: exact),
    thresholds per the rule of ``export.numbers``."""
    if style not in STYLES:
        raise ExportError(f"style must be one of {', '.join(STYLES)}, got {style!r}")
    numbers = Numbers(policy, precision)
    if style == "rules":
        return _rules_text(policy, precision)
    found = rules(policy, precision)
    header = _header(policy, numbers, found)
    if style == "paragraph":
        return "\n\n".join([*header, *(_sentence(policy, r) for r in found)]) + "\n"
    return _markdown(policy, numbers, found, header)


def _rules_text(policy: Policy, precision: int | str | None) -> str:
    numbers = Numbers(policy, precision)
    found = rules(policy, precision, times="*")
    lines = [
        f"# policy {name_text(policy.name)}: inputs in their declared domain "
        f"({', '.join(_domain_text(policy, numbers, le='<='))})"
    ]
    if unreached(policy, found):
        lines.append(f"#{unreached(policy, found)}")
    for k, rule in enumerate(found, start=1):
        conds = (
            " and ".join(
                condition_text(policy, c, le="<=", ge=">=", with_unit=False)
                for c in rule.conditions
            )
            or "always"
        )
        lines.append(f"rule {k} (leaf {rule.leaf}): if {conds} then {'; '.join(rule.consequences)}")
    return "\n".join(lines) + "\n"


_MD_SPECIAL = set("\\`*_[]<>|")


def _md(text: str) -> str:
    return "".join(f"\\{ch}" if ch in _MD_SPECIAL else ch for ch in text)


def _markdown(policy: Policy, numbers: Numbers, found: list[Rule], header: list[str]) -> str:
    # names as in the paragraph form (JSON-quoted unless plain), so that a line break in a
    # name cannot end the heading or a table row
    lines = [f"# Policy {_md(name_text(policy.name))}", ""]
    if policy.description:
        lines += [_md(free_text(policy.description)), ""]
    lines += ["| input | unit | declared domain |", "|---|---|---|"]
    for i, (inp, iv) in enumerate(zip(policy.inputs, declared_domain(policy), strict=True)):
        unit = _md(unit_text(inp.unit)) if inp.unit else ""
        lines.append(f"| {_md(name_text(inp.name))} | {unit} | {_interval(numbers, i, iv)} |")
    lines += ["", f"## Rules ({len(found)}, one per reachable leaf)", "", header[2], ""]
    if len(header) > 3:
        lines += [header[3], ""]
    for k, rule in enumerate(found, start=1):
        conds = " **and** ".join(_md(condition_text(policy, c)) for c in rule.conditions)
        then = "; ".join(_md(c) for c in rule.consequences)
        lead = f"**If** {conds}, **then** " if conds else "**In every case**, "
        lines.append(f"{k}. {lead}{then}. *(leaf {rule.leaf})*")
    return "\n".join(lines) + "\n"


def _interval(numbers: Numbers, i: int, iv: Interval) -> str:
    lo = "-∞" if math.isinf(iv.low) else numbers.boundary(i, iv.low, le=False)
    hi = "∞" if math.isinf(iv.high) else numbers.boundary(i, iv.high, le=True)
    return f"[{lo}, {hi}]"
