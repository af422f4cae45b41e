"""The question and the answer of a minimal perturbation, shared by the L∞ closed form
(``verify.robustness``) and the L1/L2 programs (``verify.convex``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from icct.ir.floats import float_up


@dataclass(frozen=True)
class Perturbation:
    """The smallest perturbation found, or radius None: nothing in the domain (with only the
    allowed features moving) leaves the allowed range."""

    radius: float | None
    witness: tuple[float, ...] | None
    leaf: int | None
    value: float | None  # the deployed output at the witness
    norm: str
    method: str
    scale: str = "units"  # "units": input units; "domain": fractions of the domain widths
    # L1 / L2: a lower bound on the smallest radius (the solvers' dual bound); equal to the
    # radius to within 1e-7 of it unless the method says "NOT certified minimal". L∞: None
    # (the radius is exact).
    lower: float | None = None


@dataclass(frozen=True)
class Query:
    """A validated min_perturbation question."""

    output: int
    above: float | None  # smallest leaf value whose deployed output exceeds b
    below: float | None  # largest leaf value whose deployed output is below a
    low: float | None
    high: float | None
    movable: np.ndarray  # (n,) bool
    width: np.ndarray  # (n,) the unit of each input's distance (ones, or domain widths)
    scale: str


def outside(q: Query, y: np.ndarray) -> np.ndarray:
    """Deployed outputs outside [a, b] (NaN counts as outside: it is in no interval)."""
    out = np.isnan(y)
    if q.high is not None:
        out |= y > q.high
    if q.low is not None:
        out |= y < q.low
    return out


def method_text(norm: str) -> str:
    """The method line of an answer in the norm ``norm``."""
    if norm == "inf":
        return "L∞ closed form per leaf (exact), witness replayed"
    kind = "LP" if norm == "1" else "SOCP"
    return f"cvxpy per leaf ({kind}), solver tolerance; witness replayed"


def weighted_distance(a: Any, b: Any, width: Any, norm: str) -> float:
    """‖(a − b) / width‖ exactly in rational arithmetic, rounded to a double: up for L∞
    (so it never understates), to nearest for L1; L2 is the square root of the exact sum
    of squares rounded to nearest (within an ulp of the real norm)."""
    terms = [
        abs(Fraction(float(u)) - Fraction(float(v))) / Fraction(float(w))
        for u, v, w in zip(np.ravel(a), np.ravel(b), np.ravel(width), strict=True)
    ]
    if norm == "inf":
        return float_up(max(terms, default=Fraction(0)))
    if norm == "1":
        return float(sum(terms, Fraction(0)))
    return math.sqrt(float(sum((t * t for t in terms), Fraction(0))))
