"""Exact number literals for generated code.

Generated C writes every double as a C99 hexadecimal literal (``float.hex``), which every
compiler reads back bit-exactly; generated Python writes ``repr``, which Python reads back
bit-exactly. The float variant's thresholds come from ``icct.ir.floats`` (float32
constants that decide like the IR's float64 comparisons).
"""

from __future__ import annotations

import math

from icct.ir.floats import nearest_float32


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
    if nearest_float32(x) != x:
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
