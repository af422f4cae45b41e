"""Output bounds over a box for a tree of few leaves, one Python float at a time.

At up to 64 leaves and ``MAX_TERMS`` leaf terms numpy's cost per call is more than the
arithmetic, so the bounds of a box are found by Python code generated once per policy
from its domain's leaf rows (``verify.regions``): per row, whether its leaf box meets the
box, each output's leaf sum at the vertices the coefficients' signs pick in the leaf box
clipped to the box, its deployed output where it can beat the best row so far, and the
first row holding each output's extreme. These are the comparisons, the float operations
in their order (Python floats are IEEE doubles) and the first-on-ties choices of the array
path in ``verify.ranges``, which the tests hold this path to, bit for bit. The witnesses
are then built for the picked rows only. Bigger trees, and a policy's first
``ARRAY_BOXES`` boxes, take the array path: the code would cost more to compile than it
saves (``worth_it``).

The generated source holds float literals (``repr``, which round-trips every double),
row and input numbers and fixed names, nothing else of the policy: no string of an input
file reaches it, and every token is checked to be one of those before the source runs.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from icct.ir import Policy, Transform

from .regions import BoxLists, Regions, region_lists

Floats = Sequence[float]
Flags = Sequence[bool]
Picker = Callable[[Floats, Floats], tuple[int, ...]]
MAX_TERMS = 512  # leaf terms (over rows and outputs) up to which code is generated
ARRAY_BOXES = 32  # a policy's first boxes, answered by the array path before code is made
Witness = Callable[[Floats, Floats, Flags, Flags, list[float]], tuple[list[float], bool]]
Ends = tuple[float, float, bool, bool]  # an input's low and high double, open low, open high


# One bound found in a box, before its replay: its leaf, an input attaining it, and
# whether that input uses an open end (in real arithmetic the bound is then a sup or inf).
# A plain tuple: at this size the cost of building a record shows.
Bound = tuple[int, list[float], bool]


@dataclass(frozen=True)
class _Leaves:
    """The domain's leaf rows as Python lists, their generated picker and the witness
    functions made so far. Each row keeps its box only where it is narrower than the
    domain's (the inputs its path splits on): a box inside the domain meets the rest of it
    everywhere."""

    leaf: list[int]
    own: list[dict[int, Ends]]  # input -> the row's ends, where they are not the domain's
    terms: tuple[tuple[tuple[tuple[int, float], ...], ...], ...]  # [row][output]: in order
    domain: list[Ends]
    picker: Picker
    zeros: Callable[[Floats, Floats], list[float]]  # the domain's point nearest 0
    witnesses: dict[tuple[int, int], Witness]  # (row, pick number) -> its witness, on demand


def worth_it(policy: Policy, dom: Regions, boxes: int) -> bool:
    """Whether ``boxes`` more boxes are answered here: the domain's leaf rows ``dom`` hold
    at most ``MAX_TERMS`` terms, and the policy has been asked for more than
    ``ARRAY_BOXES`` boxes with these. Compiling costs about 0.2 ms a term and saves about
    2 µs a term on each box (measured on a 2-core machine), so a policy asked a few times
    is answered sooner by the array path, one asked many times by the code."""
    terms = policy.memo(
        "verify.few_leaves_terms", lambda: sum(len(out) for row in dom.terms for out in row)
    )
    asked = policy.memo("verify.few_leaves_boxes", lambda: [0])  # a count, kept per policy
    asked[0] += boxes
    return terms <= MAX_TERMS and asked[0] > ARRAY_BOXES


def picks(policy: Policy, dom: Regions, box: BoxLists) -> list[Bound]:
    """The bounds of every output over ``box`` (from ``region_lists``: a box of doubles
    inside the declared domain, whose leaf rows ``dom`` are): the minima in output order,
    then the maxima."""
    t = _leaves(policy, dom)
    blo, bhi, bolo, bohi = box
    rows = t.picker(blo, bhi)
    if rows[0] < 0:  # the rows cover the domain, and the box holds a double of it
        raise RuntimeError("no leaf meets a box inside the domain (please report)")
    zero = t.zeros(blo, bhi)
    m = len(policy.outputs)
    found = []
    for k, r in enumerate(rows):
        w = t.witnesses.get((r, k))
        if w is None:
            w = t.witnesses[r, k] = _compiled(_witness_source(t, r, k % m, k >= m), "witness")
        x, open_end = w(blo, bhi, bolo, bohi, zero)
        found.append((t.leaf[r], x, open_end))
    return found


def _nearest_zero(a: float, b: float) -> float:
    """np.clip(0.0, a, b), signed zeros included."""
    z = 0.0 if a < 0.0 else a
    return z if z < b else b


def _leaves(policy: Policy, dom: Regions) -> _Leaves:
    def build() -> _Leaves:
        domain = list(zip(*region_lists(policy), strict=True))
        own = []
        for row in zip(
            dom.lo.tolist(),
            dom.hi.tolist(),
            dom.open_low.tolist(),
            dom.open_high.tolist(),
            strict=True,
        ):
            ends = list(zip(*row, strict=True))
            own.append({i: e for i, e in enumerate(ends) if not _same(e, domain[i])})
        transforms = [out.transform for out in policy.outputs]
        source = _source(own, dom.bias.tolist(), dom.terms, domain, transforms)
        picker = _compiled(source, "pick")
        zeros = [_nearest_zero_source(lo, hi, i) for i, (lo, hi, _, _) in enumerate(domain)]
        zeros_source = f"def zeros(blo, bhi):\n    return [{', '.join(zeros)}]\n"
        return _Leaves(
            dom.leaf.tolist(), own, dom.terms, domain, picker, _compiled(zeros_source, "zeros"), {}
        )

    return policy.memo("verify.few_leaves", build)


def _same(a: Ends, b: Ends) -> bool:
    """The same doubles (-0.0 is not 0.0) and the same open flags."""
    return (
        all(
            x == y and math.copysign(1.0, x) == math.copysign(1.0, y)
            for x, y in zip(a[:2], b[:2], strict=True)
        )
        and a[2:] == b[2:]
    )


# Every name the generated functions use: keywords, their own names, variables, and
# numbered variables (an output's or an input's number after one letter); "row" is in
# their comments.
_NAMES = re.compile(
    r"(def|if|else|and|or|not|return|True|False|pick|zeros|witness|copy|row"
    r"|blo|bhi|bolo|bohi|zero|x|d|u|y|z|a|b|_tanh|_nz|[vVsSkKaAbB][0-9]+)"
)
_WORDS = re.compile(r"(?<!\w)[A-Za-z_]\w*")  # names (not the e of 1e-05)


def _compiled(source: str, name: str) -> Any:
    """The function ``name`` defined by ``source``, once ``source`` is seen to hold no
    string, escape or other character outside ASCII and no name but ``_NAMES``: numbers,
    operators and fixed names only, whatever went into writing it."""
    unknown = [w for w in _WORDS.findall(source) if not _NAMES.fullmatch(w)]
    if unknown or not source.isascii() or any(c in source for c in "'\"\\"):
        raise RuntimeError(
            f"generated code holds {unknown[:1] or 'a quote or escape'} (please report)"
        )
    space: dict[str, object] = {"_tanh": math.tanh, "_nz": _nearest_zero}
    exec(compile(source, f"<verify.few_leaves {name}>", "exec"), space)
    return space[name]


def _lit(v: float) -> str:
    """A finite double as Python source that evaluates to exactly it (the leaf boxes'
    ends are doubles of the domain, coefficients and transform ends finite: an inf would
    be a NameError here, not a wrong bound)."""
    return f"({float(v)!r})"


def _deployed(t: Transform, u: str) -> str:
    """``verify.rounding.deployed`` of the variable ``u``, written out: the same float
    operations in the same order (``high - low`` is computed here, as one double)."""
    if t.kind == "identity":
        return u
    low, high = t.ends()
    if t.kind == "clip":
        return (
            f"{_lit(low)} if {u} < {_lit(low)} else ({_lit(high)} if {u} > {_lit(high)} else {u})"
        )
    return f"{_lit(low)} + (0.5 * (_tanh({u}) + 1.0)) * {_lit(high - low)}"


def _source(
    own: list[dict[int, Ends]],
    bias: list[list[float]],
    terms: Sequence[Sequence[Sequence[tuple[int, float]]]],
    domain: list[Ends],
    transforms: list[Transform],
) -> str:
    """The picker: ``pick(blo, bhi)`` gives, for a box of doubles inside the domain, the
    row of each output's minimum (in output order) and then of each maximum, the first row
    on ties (-1 where no row meets the box). Leaf sums are written one term a line: the
    same additions in the same order, and no nesting that Python's parser limits."""
    m = len(transforms)
    lines = ["def pick(blo, bhi):"]
    shared = {f for r, row in enumerate(terms) for out in row for f, _ in out if f not in own[r]}
    for f in sorted(shared):  # the domain's ends clipped to the box, as for every row
        lo, hi = _lit(domain[f][0]), _lit(domain[f][1])
        lines.append(f"    A{f} = {lo} if {lo} > blo[{f}] else blo[{f}]")
        lines.append(f"    B{f} = {hi} if {hi} < bhi[{f}] else bhi[{f}]")
    for j in range(m):
        lines.append(f"    v{j} = V{j} = s{j} = S{j} = 0.0")
        lines.append(f"    k{j} = K{j} = -1")
    for r, row in enumerate(terms):
        meet = " and ".join(
            f"{_lit(lo)} <= bhi[{i}] and {_lit(hi)} >= blo[{i}]"
            for i, (lo, hi, _, _) in sorted(own[r].items())
        )
        lines.append(f"    if {meet or 'True'}:  # row {r}")
        used = {f for out in row for f, _ in out if f in own[r]}
        for f in sorted(used):  # the row's ends clipped to the box (the box's on ties)
            lo, hi = _lit(own[r][f][0]), _lit(own[r][f][1])
            lines.append(f"        a{f} = {lo} if {lo} > blo[{f}] else blo[{f}]")
            lines.append(f"        b{f} = {hi} if {hi} < bhi[{f}] else bhi[{f}]")
        for j in range(m):
            lines.append(f"        d = u = {_lit(bias[r][j])}")
            for f, c in row[j]:
                a, b = (f"a{f}", f"b{f}") if f in own[r] else (f"A{f}", f"B{f}")
                if c < 0:
                    a, b = b, a
                elif c == 0:  # the point nearest zero, as np.clip(0.0, a, b)
                    a = b = f"_nz({a}, {b})"
                lines.append(f"        d = d + {_lit(c)} * {a}")
                lines.append(f"        u = u + {_lit(c)} * {b}")
            t = transforms[j]
            if t.kind == "identity":
                lines.append(f"        if d < v{j} or k{j} < 0:")
                lines.append(f"            v{j} = d")
                lines.append(f"            k{j} = {r}")
                lines.append(f"        if u > V{j} or K{j} < 0:")
                lines.append(f"            V{j} = u")
                lines.append(f"            K{j} = {r}")
                continue
            # deployed is non-decreasing (what the bounds rest on, verify.rounding): a
            # leaf value not below the best row's cannot give a smaller output, so only
            # the others are transformed
            lines.append(f"        if d < s{j} or k{j} < 0:")
            lines.append(f"            y = {_deployed(t, 'd')}")
            lines.append(f"            if y < v{j} or k{j} < 0:")
            lines.append(f"                v{j}, s{j}, k{j} = y, d, {r}")
            lines.append(f"        if u > S{j} or K{j} < 0:")
            lines.append(f"            y = {_deployed(t, 'u')}")
            lines.append(f"            if y > V{j} or K{j} < 0:")
            lines.append(f"                V{j}, S{j}, K{j} = y, u, {r}")
    lows = ", ".join(f"k{j}" for j in range(m))
    highs = ", ".join(f"K{j}" for j in range(m))
    lines.append(f"    return ({lows}, {highs})")
    return "\n".join(lines) + "\n"


def _witness_source(t: _Leaves, r: int, j: int, upward: bool) -> str:
    """``witness(blo, bhi, bolo, bohi, zero)`` for output j's bound in row r: the vertex of
    the row's box clipped to the box that the coefficients' signs pick (the end the maximum
    needs, or the minimum), the point nearest zero on the other inputs (``zero`` holds the
    domain's, clipped to the box), and whether a
    picked end is open (open only if open in both the row's box and the box, where the
    two share it, as ``clip_rows``)."""
    sign = 1.0 if upward else -1.0
    picked: dict[int, str] = {}
    opens: list[str] = []
    for f, c in t.terms[r][j]:
        lo, hi, olo, ohi = t.own[r].get(f, t.domain[f])
        lo_s, hi_s = _lit(lo), _lit(hi)
        if sign * c > 0:
            picked[f] = f"({hi_s} if {hi_s} < bhi[{f}] else bhi[{f}])"
            opens.append(
                f"({bool(ohi)} if {hi_s} < bhi[{f}] else "
                f"(bohi[{f}] if bhi[{f}] < {hi_s} else ({bool(ohi)} and bohi[{f}])))"
            )
        elif sign * c < 0:
            picked[f] = f"({lo_s} if {lo_s} > blo[{f}] else blo[{f}])"
            opens.append(
                f"({bool(olo)} if {lo_s} > blo[{f}] else "
                f"(bolo[{f}] if blo[{f}] > {lo_s} else ({bool(olo)} and bolo[{f}])))"
            )
    lines = ["def witness(blo, bhi, bolo, bohi, zero):", "    x = zero.copy()"]
    for i, (lo, hi, _, _) in sorted(t.own[r].items()):
        if i not in picked:
            lines.append(f"    x[{i}] = {_nearest_zero_source(lo, hi, i)}")
    lines += [f"    x[{f}] = {end}" for f, end in sorted(picked.items())]
    lines.append(f"    return x, {' or '.join(opens) or 'False'}")
    return "\n".join(lines) + "\n"


def _nearest_zero_source(lo: float, hi: float, i: int) -> str:
    """``_nearest_zero`` of input i's ends ``lo`` and ``hi`` clipped to the box, inline."""
    a, b = _lit(lo), _lit(hi)
    clipped_lo = f"({a} if {a} > blo[{i}] else blo[{i}])"
    clipped_hi = f"({b} if {b} < bhi[{i}] else bhi[{i}])"
    return f"(z if (z := (0.0 if (a := {clipped_lo}) < 0.0 else a)) < (b := {clipped_hi}) else b)"
