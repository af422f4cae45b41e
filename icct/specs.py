"""Command-line value syntax: points ``name=value,...`` and boxes ``name=lo:hi,...``.

An empty side of ``lo:hi`` is unbounded (``gap=:5`` is gap <= 5); an empty spec gives no
values. Names are the policy's input names; a name containing ``,`` or ``=`` cannot be
written in this syntax (use the Python API for such policies).
"""

from __future__ import annotations

import math

from .ir import IRError, Policy


def _pairs(spec: str, what: str) -> list[tuple[str, str]]:
    pairs: list[tuple[str, str]] = []
    seen: set[str] = set()
    if not spec.strip():
        return pairs  # no values at all (a policy without inputs, or nothing to narrow)
    for part in spec.split(","):
        if not part.strip():
            raise IRError(f"{what} {spec!r}: empty entry (write name=value,name=value)")
        name, sep, value = part.partition("=")
        name = name.strip()
        if not sep or not name:
            raise IRError(f"{what} {spec!r}: {part.strip()!r} is not of the form name=value")
        if name in seen:
            raise IRError(f"{what} {spec!r}: {name!r} is given twice")
        seen.add(name)
        pairs.append((name, value.strip()))
    return pairs


def parse_number(text: str, what: str, finite: bool = False) -> float:
    """A decimal number as Python writes it, or nan/inf unless ``finite``.

    Stricter than ``float``: ``1_0`` (which ``float`` reads as 10) is refused as a typo.
    """
    try:
        if "_" in text:
            raise ValueError(text)
        value = float(text)
    except ValueError:
        raise IRError(f"{what}: {text!r} is not a number") from None
    if finite and not math.isfinite(value):
        raise IRError(f"{what} must be finite, got {text!r}")
    return value


def _number(text: str, name: str, finite: bool) -> float:
    return parse_number(text, f"value of {name!r}", finite)


def _check_names(policy: Policy, names: list[str]) -> None:
    known = set(policy.input_names)
    for name in names:
        if name not in known:
            policy.input_index(name)  # raises with the list of valid names


def parse_values(policy: Policy, spec: str, *, finite: bool, complete: bool) -> dict[str, float]:
    """``name=value,...``: values for some (or, with ``complete``, all) inputs.

    NaN and infinities are accepted unless ``finite`` (they are out of domain, and the
    evaluator still routes them: NaN goes to the false child).
    """
    pairs = _pairs(spec, "input values")
    _check_names(policy, [n for n, _ in pairs])
    values = {name: _number(text, name, finite) for name, text in pairs}
    if complete:
        missing = [n for n in policy.input_names if n not in values]
        if missing:
            raise IRError(f"missing values for inputs: {', '.join(missing)}")
    return values


def parse_range(text: str, what: str) -> tuple[float | None, float | None]:
    """``lo:hi``, closed, an empty side meaning unbounded; finite numbers only."""
    lo_text, sep, hi_text = text.partition(":")
    if not sep:
        raise IRError(f"{what}: {text!r} is not of the form lo:hi")
    lo = parse_number(lo_text.strip(), what, True) if lo_text.strip() else None
    hi = parse_number(hi_text.strip(), what, True) if hi_text.strip() else None
    if lo is not None and hi is not None and lo > hi:
        raise IRError(f"{what}: low {lo!r} > high {hi!r}")
    return lo, hi


def parse_box(policy: Policy, spec: str) -> dict[str, tuple[float | None, float | None]]:
    """``name=lo:hi,...``: closed bounds per input, an empty side meaning unbounded."""
    pairs = _pairs(spec, "box")
    _check_names(policy, [n for n, _ in pairs])
    return {name: parse_range(text, f"bounds of {name!r}") for name, text in pairs}
