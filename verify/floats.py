"""Float64 facts the analyses rely on: ordering doubles as integers, and the leaf-value
thresholds at which a deployed (transformed) output crosses a bound.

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

import numpy as np

from icct.ir import Transform

DBL_MAX = float(np.finfo(np.float64).max)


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
    low, high = float(transform.low), float(transform.high)  # type: ignore[arg-type]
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
