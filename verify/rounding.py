"""How far the controller's float64 arithmetic can be from exact, and where its deployed
outputs cross a bound: the ε rounding bound of a linear leaf (the one the SMT, LP and
closed-loop encodings all use), doubles ordered as integers, and the leaf-value thresholds
at which a transformed output crosses a bound. Directed rounding of rationals lives in
``icct.ir.floats``.

Every transform the IR deploys is non-decreasing in the leaf value u when computed in
float64 (identity and clip trivially; tanh_affine because each of its float operations is
monotone and the C library's tanh is non-decreasing), so "y > b" is exactly "u >= some
float u_b" and "y < a" is exactly "u <= some float u_a". Those thresholds are found by
bisection over the doubles themselves, with the deployed transform, so they are exact for
what the controller really computes, including the ulp by which tanh_affine may overshoot.
"""

from __future__ import annotations

import functools
import math
import struct
from collections.abc import Sequence
from fractions import Fraction

import numpy as np

from icct.ir import Transform
from icct.ir.floats import DBL_MAX, float_down, float_up

UNIT_ROUNDOFF = Fraction(1, 2**53)  # u of float64
TINY = Fraction(1, 2**1074)  # smallest subnormal: the absolute error of an underflowing op


def rounding_bound(bias: float, coefs: Sequence[float], magnitudes: Sequence[float]) -> Fraction:
    """A bound on |float64 leaf sum − exact sum| for ``((bias + c0·x0) + c1·x1) + ...`` with
    |xᵢ| ≤ magnitudes[i]: 2(k+1)·u·(|bias| + Σ|cᵢ|·mᵢ) + 2(k+1)·2⁻¹⁰⁷⁴ for k terms (the
    standard bound for a left-to-right sum of products, with a factor 2 of headroom, and one
    underflow error per operation); 0 for a leaf without terms (the bias is exact)."""
    k = len(coefs)
    if not k:
        return Fraction(0)
    size = abs(Fraction(bias)) + sum(
        (abs(Fraction(c)) * Fraction(m) for c, m in zip(coefs, magnitudes, strict=True)),
        Fraction(0),
    )
    return 2 * (k + 1) * UNIT_ROUNDOFF * size + 2 * (k + 1) * TINY


def rounding_bounds(
    bias: np.ndarray, coef: np.ndarray, n_terms: np.ndarray, magnitudes: np.ndarray
) -> np.ndarray:
    """``rounding_bound`` for many leaves at once, as float64 upper bounds: bias (L,),
    coef (L, n) with zeros where a term is absent, n_terms (L,), magnitudes (L, n). Computed
    in float with the size's own rounding covered (relative 1e-10 ≫ (n+4)·u), +inf where it
    overflows."""
    k = n_terms.astype(np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        size = np.abs(bias) + (np.abs(coef) * magnitudes).sum(axis=1)
        eps = 2 * (k + 1) * 2.0**-53 * size * (1 + 1e-10) + 4 * (k + 1) * 2.0**-1074
    eps = np.where(np.isnan(eps), np.inf, eps)
    return np.where(n_terms > 0, eps, 0.0)


def _key(x: float) -> int:
    """An integer that orders like the double x (−0.0 and 0.0 share a key)."""
    (bits,) = struct.unpack("<q", struct.pack("<d", x))
    return bits if bits >= 0 else -(bits & 0x7FFFFFFFFFFFFFFF)


def _from_key(k: int) -> float:
    bits = k if k >= 0 else (-k) | (1 << 63)
    (x,) = struct.unpack("<d", struct.pack("<Q", bits & 0xFFFFFFFFFFFFFFFF))
    return x


def deployed(transform: Transform, u: float) -> float:
    """The deployed output for one leaf value: the same float64 operations, in the same
    order, as the reference ``icct.ir.apply_transform`` (which the tests hold it to)."""
    if transform.kind == "identity":
        return u
    low, high = transform.ends()
    if transform.kind == "clip":
        return low if u < low else (high if u > high else u)
    return low + (0.5 * (math.tanh(u) + 1.0)) * (high - low)


@functools.lru_cache(maxsize=4096)
def first_above(transform: Transform, b: float) -> float | None:
    """Smallest finite double u with deployed(u) > b, or None when no finite u gives it."""
    lo, hi = _key(-DBL_MAX), _key(DBL_MAX)
    if not deployed(transform, _from_key(hi)) > b:
        return None
    if deployed(transform, _from_key(lo)) > b:
        return _from_key(lo)
    while hi - lo > 1:  # invariant: deployed(lo) <= b < deployed(hi)
        mid = (lo + hi) // 2
        if deployed(transform, _from_key(mid)) > b:
            hi = mid
        else:
            lo = mid
    return _from_key(hi)


@functools.lru_cache(maxsize=4096)
def last_below(transform: Transform, a: float) -> float | None:
    """Largest finite double u with deployed(u) < a, or None when no finite u gives it."""
    lo, hi = _key(-DBL_MAX), _key(DBL_MAX)
    if not deployed(transform, _from_key(lo)) < a:
        return None
    if deployed(transform, _from_key(hi)) < a:
        return _from_key(hi)
    while hi - lo > 1:  # invariant: deployed(lo) < a <= deployed(hi)
        mid = (lo + hi) // 2
        if deployed(transform, _from_key(mid)) < a:
            lo = mid
        else:
            hi = mid
    return _from_key(lo)


def leaf_value_condition(transform: Transform, op: str, v: Fraction) -> tuple[str, float] | bool:
    """``y op v`` for the deployed output y = transform(u) of a float leaf value u, as the
    exactly equivalent condition ``u op' edge`` on u (op' one of <, <=, >, >=), or a constant
    truth value when no finite u or every finite u satisfies it. ``op``: <=, <, >=, >.

    y > v holds iff y > float_down(v) (no double lies strictly between v and it), iff
    u >= first_above(float_down(v)); y < v iff u <= last_below(float_up(v)); <= and >= are
    their negations."""
    if op in ("<=", ">"):
        edge = first_above(transform, float_down(v))
        if edge is None:
            return op == "<="
        return ("<", edge) if op == "<=" else (">=", edge)
    edge = last_below(transform, float_up(v))
    if edge is None:
        return op == ">="
    return ("<=", edge) if op == "<" else (">", edge)
