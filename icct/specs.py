"""Command-line value syntax: points ``name=value,...`` and boxes ``name=lo:hi,...``.

An empty side of ``lo:hi`` is unbounded (``gap=:5`` is gap <= 5); an empty spec gives no
values. Names are the policy's input names; a name containing ``,`` or ``=`` cannot be
written in this syntax (use the Python API for such policies).
"""

from __future__ import annotations

import math
import re

from .display import number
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


# The numbers of the files icct reads (JSON, TOML, CSV cells): an ASCII decimal, or one of
# TOML's words for the infinities and NaN. Python's float() also takes "1_0", "Infinity",
# "  5 " and other scripts' digits ("١٢" is 12); none of those is a number here.
_DECIMAL = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", re.ASCII)
_WORDS = {
    "inf": math.inf,
    "+inf": math.inf,
    "-inf": -math.inf,
    "nan": math.nan,
    "+nan": math.nan,
    "-nan": math.nan,
}


def parse_number(text: str, what: str, finite: bool = False) -> float:
    """A number as the files icct reads write it: a decimal in ASCII digits (``-2``,
    ``0.5``, ``.5``, ``1e-3``) or ``inf``, ``-inf``, ``nan`` (TOML's words), the latter
    refused when ``finite``. A decimal beyond the float64 range (``1e999``) is refused as
    the policy loader refuses it, not read as infinity."""
    if _DECIMAL.fullmatch(text):
        value = float(text)
        if math.isinf(value):
            raise IRError(f"{what}: {text!r} is out of the float64 range")
    elif text in _WORDS:
        value = _WORDS[text]
    else:
        raise IRError(
            f"{what}: {text!r} is not a number (write e.g. 2, -0.5, 1e-3"
            f"{'' if finite else ', inf or nan'})"
        )
    if finite and not math.isfinite(value):
        raise IRError(f"{what} must be a finite number, got {text!r}")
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
    """``lo:hi``, closed; an empty side, ``-inf`` (low) or ``inf`` (high) is unbounded, as
    in a property file's ``[domain]``."""
    lo_text, sep, hi_text = text.partition(":")
    if not sep:
        raise IRError(f"{what}: {text!r} is not of the form lo:hi")
    lo, hi = (parse_number(t.strip(), what) if t.strip() else None for t in (lo_text, hi_text))
    if any(end is not None and math.isnan(end) for end in (lo, hi)):
        raise IRError(f"{what}: {text!r}: an end is nan")
    if lo == math.inf or hi == -math.inf:
        raise IRError(f"{what}: {text!r} holds no number (low inf or high -inf)")
    lo = None if lo == -math.inf else lo
    hi = None if hi == math.inf else hi
    if lo is not None and hi is not None and lo > hi:
        raise IRError(f"{what}: low {number(lo)} > high {number(hi)}")
    return lo, hi


def parse_box(policy: Policy, spec: str) -> dict[str, tuple[float | None, float | None]]:
    """``name=lo:hi,...``: closed bounds per input, an empty side meaning unbounded."""
    pairs = _pairs(spec, "box")
    _check_names(policy, [n for n, _ in pairs])
    return {name: parse_range(text, f"bounds of {name!r}") for name, text in pairs}


def parse_allowed(policy: Policy, spec: str) -> tuple[str, tuple[float | None, float | None]]:
    """``output=lo:hi``: one output of the policy and its allowed range (``parse_range``)."""
    example = f"{(policy.output_names or ('y',))[0]}=-1:1"
    if "=" not in spec:
        raise IRError(
            f"--allowed {spec!r}: write the output and its range, OUTPUT=LO:HI (e.g. {example})"
        )
    pairs = _pairs(spec, "--allowed")
    if len(pairs) != 1:
        raise IRError(f"--allowed {spec!r}: expected one OUTPUT=LO:HI (e.g. {example})")
    name, text = pairs[0]
    if name not in policy.output_names:
        raise IRError(
            f"--allowed: unknown output {name!r}; outputs: {', '.join(policy.output_names)}"
        )
    return name, parse_range(text, f"--allowed {name}")
