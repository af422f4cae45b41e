"""Exact number literals for generated code, and float32 thresholds that decide like float64.

Generated C writes every double as a C99 hexadecimal literal (``float.hex``), which every
compiler reads back bit-exactly; generated Python writes ``repr``, which Python reads back
bit-exactly. The float variant compares a float input ``f`` against a float constant chosen
so that the comparison has the same outcome as the IR's float64 comparison ``double(f) op t``
for every float ``f`` (NaN and infinities included).
"""

from __future__ import annotations

import math
import sys

import numpy as np

FLOAT_MAX = float(np.finfo(np.float32).max)
DOUBLE_MAX = sys.float_info.max


def _to_float32(x: float) -> float:
    """Nearest float32 (ties to even), as a Python float; beyond the range: +-inf."""
    with np.errstate(over="ignore"):
        return float(np.float32(x))


def _next_float32(x: float, toward: float) -> float:
    with np.errstate(over="ignore"):  # FLOAT_MAX -> inf is wanted
        return float(np.nextafter(np.float32(x), np.float32(toward)))


def float_at_most(t: float) -> float:
    """Largest float32 F with F <= t (``-inf`` below the float32 range).

    For every float32 f (NaN included): ``f <= t`` (in float64) iff ``f <= F``.
    """
    r = _to_float32(t)
    return _next_float32(r, -math.inf) if r > t else r


def float_at_least(t: float) -> float:
    """Smallest float32 F with F >= t (``+inf`` above the float32 range).

    For every float32 f: ``f < t`` iff ``f < F`` and ``f >= t`` iff ``f >= F``.
    """
    r = _to_float32(t)
    return _next_float32(r, math.inf) if r < t else r


def float_below(t: float) -> float:
    """Largest float32 F with F < t: for every float32 f, ``f < t`` iff ``f <= F``."""
    return _next_float32(float_at_least(t), -math.inf)


def float_le_threshold(op: str, t: float) -> float:
    """The float32 F such that ``f <= F`` decides ``double(f) op t`` for every float32 f."""
    return float_at_most(t) if op == "<=" else float_below(t)


def double_le_threshold(op: str, t: float) -> float:
    """The double T such that ``x <= T`` decides ``x op t`` for every double x (NaN too)."""
    return t if op == "<=" else math.nextafter(t, -math.inf)


def nearest_float32(x: float) -> float:
    """A leaf constant in float arithmetic: the nearest float32 (may overflow to inf)."""
    return _to_float32(x)


def c_double(x: float) -> str:
    """A C99 hexadecimal literal for a finite double, read back bit-exactly; negative
    values in parentheses so the literal can stand anywhere in an expression."""
    if math.isnan(x):
        raise ValueError("NaN has no place in generated code")
    if math.isinf(x):
        return "HUGE_VAL" if x > 0 else "(-HUGE_VAL)"
    text = _trim_hex(x.hex())
    return f"({text})" if text.startswith("-") else text


def c_float(x: float) -> str:
    """A C99 hexadecimal float literal for a float32 value (``HUGE_VALF`` for infinity)."""
    if math.isnan(x):
        raise ValueError("NaN has no place in generated code")
    if math.isinf(x):
        return "HUGE_VALF" if x > 0 else "(-HUGE_VALF)"
    if _to_float32(x) != x:
        raise ValueError(f"{x!r} is not a float32 value")
    text = _trim_hex(x.hex()) + "f"
    return f"({text})" if text.startswith("-") else text


def _trim_hex(text: str) -> str:
    """``0x1.8000000000000p+1`` -> ``0x1.8p+1`` (same value, shorter)."""
    mantissa, exponent = text.split("p")
    if "." in mantissa:
        mantissa = mantissa.rstrip("0").rstrip(".")
    return f"{mantissa}p{exponent}"


def py_float(x: float) -> str:
    """A Python literal read back bit-exactly (``repr``; an infinity as ``math.inf``);
    negative values in parentheses."""
    x = float(x)
    if math.isnan(x):
        raise ValueError("NaN has no place in generated code")
    if math.isinf(x):
        return "math.inf" if x > 0 else "(-math.inf)"
    text = repr(x)
    return f"({text})" if text.startswith("-") else text
