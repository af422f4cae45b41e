"""Float facts every layer relies on, in one place: directed rounding of exact rationals
to doubles, the ``<=`` form of a split's comparison, and float32 neighbours.

A split ``x < t`` on doubles is ``x <= nextafter(t, -inf)`` (NaN fails both), so every
comparison has a ``<=`` form (``le_threshold``). The float32 helpers serve generated code's
float variant: a float32 constant F such that ``f <= F`` (or ``f < F``) decides the IR's
float64 comparison ``double(f) op t`` for every float32 ``f``, NaN and infinities included.
"""

from __future__ import annotations

import math
import sys
from fractions import Fraction

import numpy as np

DBL_MAX = sys.float_info.max
FLOAT_MAX = float(np.finfo(np.float32).max)
_DBL_MAX_Q = Fraction(DBL_MAX)


def float_down(q: Fraction) -> float:
    """Largest double <= q (DBL_MAX above it, -inf below -DBL_MAX)."""
    if abs(q) > _DBL_MAX_Q:
        return DBL_MAX if q > 0 else -math.inf
    f = float(q)
    return f if Fraction(f) <= q else math.nextafter(f, -math.inf)


def float_up(q: Fraction) -> float:
    """Smallest double >= q (inf above DBL_MAX, -DBL_MAX below -DBL_MAX)."""
    if abs(q) > _DBL_MAX_Q:
        return math.inf if q > 0 else -DBL_MAX
    f = float(q)
    return f if Fraction(f) >= q else math.nextafter(f, math.inf)


def le_threshold(op: str, t: float) -> float:
    """The double T such that ``x <= T`` decides ``x op t`` for every double x (NaN too)."""
    return t if op == "<=" else math.nextafter(t, -math.inf)


def nearest_float32(x: float) -> float:
    """Nearest float32 (ties to even), as a Python float; beyond the range: ±inf."""
    with np.errstate(over="ignore"):
        return float(np.float32(x))


def _next_float32(x: float, toward: float) -> float:
    with np.errstate(over="ignore"):  # FLOAT_MAX -> inf is wanted
        return float(np.nextafter(np.float32(x), np.float32(toward)))


def float32_at_most(t: float) -> float:
    """Largest float32 F with F <= t (``-inf`` below the float32 range).

    For every float32 f (NaN included): ``f <= t`` (in float64) iff ``f <= F``.
    """
    r = nearest_float32(t)
    return _next_float32(r, -math.inf) if r > t else r


def float32_at_least(t: float) -> float:
    """Smallest float32 F with F >= t (``+inf`` above the float32 range).

    For every float32 f: ``f < t`` iff ``f < F`` and ``f >= t`` iff ``f >= F``.
    """
    r = nearest_float32(t)
    return _next_float32(r, math.inf) if r < t else r


def float32_below(t: float) -> float:
    """Largest float32 F with F < t: for every float32 f, ``f < t`` iff ``f <= F``."""
    return _next_float32(float32_at_least(t), -math.inf)


def float32_le_threshold(op: str, t: float) -> float:
    """The float32 F such that ``f <= F`` decides ``double(f) op t`` for every float32 f."""
    return float32_at_most(t) if op == "<=" else float32_below(t)
