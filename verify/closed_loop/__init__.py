"""Safety of a tree controller in closed loop with a plant model, by four methods.

- ``bmc``: z3 bounded model checking (``bmc.py``);
- ``intervals``: box propagation, sound but incomplete (``intervals.py``);
- ``polytopes``: exact piecewise-affine reachability by LPs per leaf piece (``polytopes.py``);
- ``invariant``: safety forever, a forward-invariant polytope (``invariant.py``).

``check_closed_loop`` (``check.py``) runs one of them under one wall-clock budget;
``common.py`` holds the question, the answer and float64 replay.
"""

from .bmc import bmc
from .check import check_closed_loop
from .common import (
    ClosedLoopResult,
    falsify,
    first_violation,
    parse_init,
    parse_safe,
    replay,
    state_policy,
)
from .intervals import intervals, reach

__all__ = [
    "ClosedLoopResult",
    "bmc",
    "check_closed_loop",
    "falsify",
    "first_violation",
    "intervals",
    "parse_init",
    "parse_safe",
    "reach",
    "replay",
    "state_policy",
]
