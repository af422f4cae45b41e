"""Numbers for people: thresholds that never print ambiguously, rounded coefficients.

The threshold rule (pictures and text alike). A boundary ``t`` on input ``x`` is shown with
``precision`` significant digits as ``s``, unless that would misstate a decision; then one
more digit is tried, and so on, up to ``repr`` (17 digits at most, always exact). ``s`` is
accepted only if

1. the input ``x = float(s)`` takes the side the text claims: for a ``<=`` boundary
   (shown ``x ≤ s`` / ``x > s``) ``float(s) <= t``; for a ``<`` boundary (``x < s`` /
   ``x ≥ s``) ``float(s) >= t``; and
2. ``s`` keeps the strict order of ``t`` against every other landmark of the same input
   (every threshold of a split on it and its finite domain bounds): no landmark lies
   between ``s`` and ``t`` or equals ``s`` unless it equals ``t``.

So rounding never merges two different thresholds, never reorders them or a bound, and the
printed number itself is always routed as printed. ``precision="exact"`` (or None) prints
every number exactly (``repr``). A zero prints as ``0`` (``-0.0`` compares like ``0.0``).
"""

from __future__ import annotations

import bisect
import math

from icct.display import number
from icct.ir import Policy, Split

from .errors import ExportError

MAX_DIGITS = 17


def check_precision(precision: int | str | None) -> int | None:
    """Significant digits, or None for exact numbers (``"exact"``, the command line's word,
    means the same)."""
    if precision == "exact":
        return None
    if precision is not None and (
        isinstance(precision, bool)
        or not isinstance(precision, int)
        or not 1 <= precision <= MAX_DIGITS
    ):
        raise ExportError(
            f"precision must be a number of significant digits from 1 to "
            f"{MAX_DIGITS} (or 'exact'), got {precision!r}"
        )
    return precision


def exact(x: float) -> str:
    return "0" if x == 0 else number(x)


def _tidy(text: str) -> str:
    """``2.0`` -> ``2``, ``1e-05`` -> ``1e-5``: shorter, same value."""
    mantissa, e, exponent = text.partition("e")
    if "." in mantissa:
        mantissa = mantissa.rstrip("0").rstrip(".")
    if e:
        sign = "-" if exponent.startswith("-") else ""
        exponent = sign + exponent.lstrip("+-").lstrip("0")
        return f"{mantissa}e{exponent}"
    return mantissa


class Numbers:
    """Formats the numbers of one policy at one precision."""

    def __init__(self, policy: Policy, precision: int | str | None) -> None:
        self.precision = check_precision(precision)
        marks: list[set[float]] = [set() for _ in policy.inputs]
        for node in policy.nodes:
            if isinstance(node, Split):
                marks[node.feature].add(float(node.threshold) + 0.0)
        for i, inp in enumerate(policy.inputs):
            marks[i].update(b + 0.0 for b in (inp.low, inp.high) if b is not None)
        self.landmarks = [sorted(m) for m in marks]

    def value(self, x: float) -> str:
        """A coefficient, bias or output value: ``precision`` significant digits."""
        if self.precision is None or not math.isfinite(x):
            return exact(x)
        text = "0" if x == 0 else _tidy(f"{x:.{self.precision}g}")
        # a finite number never prints as one that reads back as infinity
        return text if math.isfinite(float(text)) else exact(x)

    def boundary(self, feature: int, t: float, le: bool) -> str:
        """Threshold or bound ``t`` of input ``feature``; ``le``: the boundary splits
        ``x <= t`` from ``x > t`` (else ``x < t`` from ``x >= t``)."""
        if self.precision is None:
            return exact(t)
        for digits in range(self.precision, MAX_DIGITS + 1):
            text = "0" if t == 0 else _tidy(f"{t:.{digits}g}")
            if self._faithful(feature, t, le, float(text)):
                return text
        return exact(t)

    def _faithful(self, feature: int, t: float, le: bool, d: float) -> bool:
        if not math.isfinite(d) or ((d > t) if le else (d < t)):
            return False  # "1.798e308" for the largest double would read back as inf
        marks = self.landmarks[feature]
        lo, hi = min(d, t), max(d, t)
        # landmarks in [lo, hi] other than t itself break the order
        start = bisect.bisect_left(marks, lo)
        end = bisect.bisect_right(marks, hi)
        return all(m == t for m in marks[start:end])
