"""Directed rounding of exact rationals to doubles (``icct.ir.floats``), beyond the float64
range included: checked against the doubles' own order, one double at a time."""

from __future__ import annotations

import math
from fractions import Fraction

from hypothesis import given
from hypothesis import strategies as st

from icct.ir.floats import DBL_MAX, float_down, float_up

finite = st.floats(allow_nan=False, allow_infinity=False)


@st.composite
def rationals(draw: st.DrawFn) -> Fraction:
    """A double, a point between two neighbouring doubles, or a rational past DBL_MAX."""
    a = draw(finite)
    kind = draw(st.sampled_from(["double", "between", "beyond"]))
    if kind == "double":
        return Fraction(a)
    if kind == "between":
        b = math.nextafter(a, math.inf)
        if math.isinf(b):
            return Fraction(a) + 1
        w = draw(st.fractions(min_value=Fraction(1, 1000), max_value=Fraction(999, 1000)))
        return Fraction(a) + w * (Fraction(b) - Fraction(a))
    extra = draw(st.fractions(min_value=Fraction(1, 10**6), max_value=Fraction(10**6)))
    scale = draw(st.sampled_from([1, 2**969, 2**971, Fraction(DBL_MAX)]))  # half an ulp: 2**970
    return (Fraction(DBL_MAX) + extra * scale) * draw(st.sampled_from([1, -1]))


@given(rationals())
def test_float_down_is_the_largest_double_at_most_q(q: Fraction) -> None:
    d = float_down(q)
    assert (math.isinf(d) and d < 0) or Fraction(d) <= q
    above = math.nextafter(d, math.inf)
    assert math.isinf(above) or Fraction(above) > q


@given(rationals())
def test_float_up_is_the_smallest_double_at_least_q(q: Fraction) -> None:
    u = float_up(q)
    assert (math.isinf(u) and u > 0) or Fraction(u) >= q
    below = math.nextafter(u, -math.inf)
    assert math.isinf(below) or Fraction(below) < q


def test_past_dbl_max_the_rounding_is_to_dbl_max_or_infinity() -> None:
    for big in (Fraction(DBL_MAX) + 1, 2 * Fraction(DBL_MAX), Fraction(10**400)):
        assert (float_down(big), float_up(big)) == (DBL_MAX, math.inf)
        assert (float_down(-big), float_up(-big)) == (-math.inf, -DBL_MAX)
    assert float_down(Fraction(DBL_MAX)) == float_up(Fraction(DBL_MAX)) == DBL_MAX
