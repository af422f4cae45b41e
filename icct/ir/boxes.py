"""Input boxes with exact open/closed ends, and the box of inputs reaching each node.

The domain is a set of finite reals; an infinite end is always open. A split ``x <= t``
gives its true child ``(.., t]`` and its false child ``(t, ..)``; ``x < t`` gives
``(.., t)`` and ``[t, ..)``. Inputs are float64, so a node is reachable exactly when its
box contains a float64 (``(1.0, nextafter(1.0, 2.0))`` contains reals but no double).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from .errors import IRError
from .model import Policy, Split


@dataclass(frozen=True)
class Interval:
    """A set of reals between ``low`` and ``high``; each end open or closed."""

    low: float = -math.inf
    high: float = math.inf
    low_closed: bool = False
    high_closed: bool = False

    def __post_init__(self) -> None:
        if type(self.low) is not float or type(self.high) is not float:
            object.__setattr__(self, "low", _double(self.low, "interval"))
            object.__setattr__(self, "high", _double(self.high, "interval"))
        if math.isnan(self.low) or math.isnan(self.high):
            raise IRError("interval ends must not be NaN")
        if math.isinf(self.low):
            object.__setattr__(self, "low_closed", False)
        if math.isinf(self.high):
            object.__setattr__(self, "high_closed", False)

    @classmethod
    def closed(cls, low: float | None, high: float | None) -> Interval:
        """``[low, high]``, with ``None`` for an unbounded end."""
        lo = -math.inf if low is None else _double(low, "interval")
        hi = math.inf if high is None else _double(high, "interval")
        return cls(lo, hi, low is not None, high is not None)

    def float_bounds(self) -> tuple[float, float]:
        """Smallest and largest float64 inside (low > high when there is none)."""
        lo = self.low if self.low_closed else math.nextafter(self.low, math.inf)
        hi = self.high if self.high_closed else math.nextafter(self.high, -math.inf)
        return lo, hi

    def is_empty(self) -> bool:
        """True when no float64 lies inside."""
        lo, hi = self.float_bounds()
        return not lo <= hi

    def contains(self, x: Any) -> Any:
        """Membership of a number or an array of numbers (NaN is never inside)."""
        import numpy as np  # here: reading boxes (icct info) need not import numpy

        x = np.asarray(x, dtype=np.float64)
        above = x >= self.low if self.low_closed else x > self.low
        below = x <= self.high if self.high_closed else x < self.high
        return above & below

    def intersect(self, other: Interval) -> Interval:
        """Both intervals at once; an end shared by the two is closed only if closed in both."""
        if self.low == other.low:
            low, low_closed = self.low, self.low_closed and other.low_closed
        else:
            low, low_closed = max((self.low, self.low_closed), (other.low, other.low_closed))
        if self.high == other.high:
            high, high_closed = self.high, self.high_closed and other.high_closed
        else:
            high, high_closed = min((self.high, self.high_closed), (other.high, other.high_closed))
        return Interval(low, high, low_closed, high_closed)

    def split(self, op: str, threshold: float) -> tuple[Interval, Interval]:
        """The parts of this interval where ``x op threshold`` holds and where it fails."""
        t = float(threshold)
        if op == "<=":
            true, false = Interval(-math.inf, t, False, True), Interval(t, math.inf, False, False)
        else:
            true, false = Interval(-math.inf, t, False, False), Interval(t, math.inf, True, False)
        return self.intersect(true), self.intersect(false)

    def __str__(self) -> str:
        lo = "(-inf" if math.isinf(self.low) else f"{'[' if self.low_closed else '('}{self.low!r}"
        hi = "inf)" if math.isinf(self.high) else f"{self.high!r}{']' if self.high_closed else ')'}"
        return f"{lo}, {hi}"


@dataclass(frozen=True)
class Box:
    """A product of intervals, one per policy input, in input order."""

    intervals: tuple[Interval, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "intervals", tuple(self.intervals))

    def __iter__(self) -> Iterator[Interval]:
        return iter(self.intervals)

    def __len__(self) -> int:
        return len(self.intervals)

    def __getitem__(self, i: int) -> Interval:
        return self.intervals[i]

    def is_empty(self) -> bool:
        return any(iv.is_empty() for iv in self.intervals)

    def contains(self, X: Any) -> Any:
        """Membership of one input (bool) or each row of a batch (bool array)."""
        import numpy as np

        X = np.asarray(X, dtype=np.float64)
        single = X.ndim == 1
        X2 = X.reshape(1, -1) if single else X
        if X2.shape[1] != len(self.intervals):
            raise IRError(f"expected {len(self.intervals)} inputs, got {X2.shape[1]}")
        ok = np.ones(X2.shape[0], dtype=bool)
        for i, iv in enumerate(self.intervals):
            ok &= iv.contains(X2[:, i])
        return bool(ok[0]) if single else ok

    def intersect(self, other: Box) -> Box:
        return Box(tuple(a.intersect(b) for a, b in zip(self, other, strict=True)))

    def with_interval(self, i: int, interval: Interval) -> Box:
        ivs = list(self.intervals)
        ivs[i] = interval
        return Box(tuple(ivs))


Bounds = Mapping[str, tuple[float | None, float | None]]


def declared_domain(policy: Policy) -> Box:
    """The policy's declared operating domain (closed where bounded)."""
    return Box(tuple(Interval.closed(i.low, i.high) for i in policy.inputs))


def domain_box(policy: Policy, domain: Box | Bounds | None = None) -> Box:
    """Declared domain, intersected with ``domain`` (a Box, or name -> (low, high) with
    None for unbounded ends, closed). IRError if the result holds no float64."""
    box = declared_domain(policy)
    if domain is None:
        return box
    if isinstance(domain, Box):
        if len(domain) != len(policy.inputs):
            raise IRError(
                f"domain box has {len(domain)} intervals, the policy {len(policy.inputs)} inputs"
            )
        box = box.intersect(domain)
        for i, iv in enumerate(box):
            if iv.is_empty():
                raise IRError(
                    f"domain box does not meet the declared domain of {policy.inputs[i].name!r}"
                )
        return box
    if not isinstance(domain, Mapping):
        raise IRError(
            f"domain must be a Box or a mapping name -> (low, high), got {type(domain).__name__}"
        )
    for name, bounds in domain.items():
        i = policy.input_index(name)
        low, high = _bounds(name, bounds)
        box = box.with_interval(i, box[i].intersect(Interval.closed(low, high)))
        if box[i].is_empty():
            raise IRError(
                f"domain of {name!r} does not meet the declared domain {declared_domain(policy)[i]}"
            )
    return box


def _bounds(name: str, bounds: Any) -> tuple[float | None, float | None]:
    try:
        low, high = bounds
    except (TypeError, ValueError):
        raise IRError(
            f"domain of {name!r} must be a pair (low, high) of numbers or None, got {bounds!r}"
        ) from None
    ends = (_end(name, low), _end(name, high))
    if ends[0] is not None and ends[1] is not None and ends[0] > ends[1]:
        raise IRError(f"domain of {name!r}: low {ends[0]!r} > high {ends[1]!r}")
    return ends


def _double(value: Any, where: str) -> float:
    """An end ``value`` as the double it is: a real number (not a bool, not a string) that
    float64 holds exactly, infinities and NaN included; IRError saying ``where``
    otherwise, so no end is rounded on the way in."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise IRError(
            f"{where}: ends must be real numbers (int, float, a numpy number or a Fraction), "
            f"got {type(value).__name__} {value!r}"
        )
    try:
        end = float(value)
    except OverflowError:
        raise IRError(f"{where}: an end beyond the float64 range") from None
    if isinstance(value, numbers.Integral):
        exact = int(value) == end  # exact: a numpy integer compares after rounding
    else:
        exact = math.isnan(end) or end == value
    if not exact:
        raise IRError(f"{where}: end {value!r} is not a float64 number")
    return end


def _end(name: str, value: Any) -> float | None:
    """A box end: None, or a finite ``double``."""
    if value is None:
        return None
    end = _double(value, f"domain of {name!r}")
    if not math.isfinite(end):
        raise IRError(f"domain of {name!r}: ends must be finite numbers (use None for unbounded)")
    return end


def _walk(policy: Policy, domain: Box | Bounds | None) -> Iterator[tuple[int, list[Interval]]]:
    """Every node some domain input reaches, in preorder, with the intervals of the inputs
    reaching it.

    Depth-first with undo: the yielded list is live (it changes as the walk goes on; copy
    what you keep), so the walk itself costs O(nodes + inputs) time and O(depth + inputs)
    memory.
    """
    root = domain_box(policy, domain)
    if root.is_empty():
        return
    ivs = list(root)
    nodes = policy.nodes
    # entries: (node, feature, interval) = set ivs[feature] = interval, then visit node;
    # node -1 restores ivs[feature] = interval after both subtrees of a split are done.
    stack: list[tuple[int, int, Interval | None]] = [(0, -1, None)]
    while stack:
        i, f, iv = stack.pop()
        if i < 0:
            assert iv is not None  # a restore entry carries the interval it restores
            ivs[f] = iv
            continue
        if f >= 0:
            assert iv is not None  # only the root entry (f = -1) carries none
            stack.append((-1, f, ivs[f]))
            ivs[f] = iv
        node = nodes[i]
        yield i, ivs
        if isinstance(node, Split):
            true_iv, false_iv = ivs[node.feature].split(node.op, node.threshold)
            if not false_iv.is_empty():
                stack.append((node.false, node.feature, false_iv))
            if not true_iv.is_empty():
                stack.append((node.true, node.feature, true_iv))


def reachable(policy: Policy, domain: Box | Bounds | None = None) -> set[int]:
    """Ids of the nodes some domain input reaches.

    The walk of ``_walk`` on each input's smallest and largest double instead of Interval
    objects (an interval holds a double exactly when those bounds are in order), which a
    large tree (``icct info``) notices."""
    bounds = [iv.float_bounds() for iv in domain_box(policy, domain)]
    if any(a > b for a, b in bounds):
        return set()
    lo, hi = [a for a, _ in bounds], [b for _, b in bounds]
    nodes = policy.nodes
    found: set[int] = set()
    # entries: (node, feature, low, high): set the feature's bounds, then visit the node;
    # node -1 restores them after both subtrees are done.
    stack: list[tuple[int, int, float, float]] = [(0, -1, 0.0, 0.0)]
    down, up = -math.inf, math.inf
    while stack:
        i, f, a, b = stack.pop()
        if i < 0:
            lo[f], hi[f] = a, b
            continue
        if f >= 0:
            stack.append((-1, f, lo[f], hi[f]))
            lo[f], hi[f] = a, b
        found.add(i)
        node = nodes[i]
        if type(node) is not Split:
            continue
        g, t = node.feature, node.threshold
        cut_hi = math.nextafter(t, down) if node.op == "<" else t  # true side: x <= cut_hi
        cut_lo = t if node.op == "<" else math.nextafter(t, up)  # false side: x >= cut_lo
        if cut_lo <= hi[g]:
            stack.append((node.false, g, max(lo[g], cut_lo), hi[g]))
        if lo[g] <= cut_hi:
            stack.append((node.true, g, lo[g], min(hi[g], cut_hi)))
    return found


def node_boxes(policy: Policy, domain: Box | Bounds | None = None) -> dict[int, Box]:
    """Box of domain inputs reaching each reachable node (memory O(nodes·inputs))."""
    return {i: Box(tuple(ivs)) for i, ivs in _walk(policy, domain)}


def leaf_boxes(policy: Policy, domain: Box | Bounds | None = None) -> dict[int, Box]:
    """For every leaf reached by some domain input: the exact box of inputs reaching it.

    Leaves no domain input reaches are absent. Keys are leaf node ids, in node order.
    """
    boxes = {
        i: Box(tuple(ivs))
        for i, ivs in _walk(policy, domain)
        if not isinstance(policy.nodes[i], Split)
    }
    return dict(sorted(boxes.items()))
