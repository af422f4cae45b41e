"""``check_closed_loop``: one closed-loop question, one method, one wall-clock budget."""

from __future__ import annotations

import time
from typing import Literal

import numpy as np

from icct.ir import Policy

from ..expressions import Formula
from ..plants import Plant, PlantError
from .bmc import bmc
from .common import ClosedLoopResult, falsify, parse_safe
from .intervals import intervals


def check_closed_loop(policy: Policy, plant: Plant, init: tuple[np.ndarray, np.ndarray],
                      safe: Formula | str, horizon: int, *,
                      method: Literal["bmc", "intervals"] = "bmc",
                      timeout: float = 60.0) -> ClosedLoopResult:
    """``bmc`` (after a cheap simulation search for a counterexample) or ``intervals``,
    with the safe set given as text or a parsed formula."""
    f = parse_safe(plant, safe) if isinstance(safe, str) else safe
    if horizon < 0:
        raise PlantError("the horizon must be >= 0")
    if method == "intervals":
        return intervals(policy, plant, init, f, horizon)
    start = time.perf_counter()
    found = falsify(policy, plant.bind(policy), init, f, horizon)
    if found is not None:
        return ClosedLoopResult("unsafe", "simulation from X0 (before bmc), replayed with the "
                                "reference evaluator", *found, time.perf_counter() - start)
    return bmc(policy, plant, init, f, horizon, timeout=timeout)

