"""``check_closed_loop``: one closed-loop question, one method, one wall-clock budget.

``method``: "polytopes" (``polytopes.py``), "bmc" (z3), "intervals" (boxes) or "auto"
(polytopes: exact up to rounding for identity/clip trees, a sound enclosure for
tanh_affine, and far faster than z3 on chained steps). ``horizon=None`` asks for safety
forever (``invariant.py``; polytopes/auto only): an invariant polytope, else a simulated
counterexample, else "unknown" with the reason and the longest bounded horizon proved in
the time left. ``timeout`` bounds the whole call, every method and every step.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Literal

import numpy as np

from icct.ir import Policy

from ..expressions import Formula, nnf
from ..lp import LP, maximize, slack_lp
from ..lp_properties import cases
from ..plants import Plant, PlantError
from .bmc import bmc
from .common import ClosedLoopResult, Deadline, falsify, parse_safe, state_policy
from .intervals import intervals
from .invariant import find_invariant
from .polytopes import Progress, polytopes

Method = Literal["auto", "polytopes", "bmc", "intervals"]
METHODS: tuple[str, ...] = ("auto", "polytopes", "bmc", "intervals")
MAX_HORIZON = 100_000
_FOREVER_STEPS = 1000  # the longest bounded horizon tried when no invariant is found
_FOREVER_FALSIFY = 200  # steps simulated from X0 when looking for a counterexample


def check_closed_loop(
    policy: Policy,
    plant: Plant,
    init: tuple[np.ndarray, np.ndarray],
    safe: Formula | str,
    horizon: int | None,
    *,
    method: Method = "auto",
    timeout: float = 60.0,
    progress: Progress | None = None,
    keep_sets: bool = False,
) -> ClosedLoopResult:
    """Safety of ``safe`` from the box ``init`` for ``horizon`` steps (None: forever).
    PlantError for a request that cannot be answered as asked (named in the message)."""
    f = parse_safe(plant, safe) if isinstance(safe, str) else safe
    if method not in METHODS:
        raise PlantError(f"unknown method {method!r}; use {', '.join(METHODS)}")
    if horizon is not None and not 0 <= horizon <= MAX_HORIZON:
        raise PlantError(f"the horizon must be between 0 and {MAX_HORIZON} steps (or inf)")
    if not (math.isfinite(timeout) and timeout > 0):
        raise PlantError("the timeout must be a positive number of seconds")
    bound = plant.bind(policy)
    deadline = Deadline(timeout)
    if horizon is None:
        if method not in ("auto", "polytopes"):
            raise PlantError(
                f"--horizon inf needs method polytopes (or auto), not {method}: "
                f"{method} only answers bounded horizons"
            )
        _require_bounded(policy, bound, f)
        return _forever(policy, bound, init, f, deadline, progress, keep_sets)
    if method == "intervals":
        return intervals(policy, bound, init, f, horizon)
    found = falsify(policy, bound, init, f, horizon)
    if found is not None:
        return ClosedLoopResult(
            "unsafe",
            "simulation from X0, replayed with the reference evaluator",
            *found,
            deadline.elapsed(),
        )
    if method == "bmc":
        return bmc(policy, bound, init, f, horizon, timeout=max(deadline.left(), 0.001))
    return polytopes(
        policy, bound, init, f, horizon, deadline=deadline, progress=progress, keep_sets=keep_sets
    )


def _forever(
    policy: Policy,
    plant: Plant,
    init: tuple[np.ndarray, np.ndarray],
    safe: Formula,
    deadline: Deadline,
    progress: Progress | None,
    keep_sets: bool,
) -> ClosedLoopResult:
    found = find_invariant(policy, plant, init, safe, deadline=deadline, progress=progress)
    if isinstance(found, ClosedLoopResult):
        return replace(found, seconds=deadline.elapsed())
    why = found
    cex = falsify(policy, plant, init, safe, _FOREVER_FALSIFY)
    if cex is not None:
        return ClosedLoopResult(
            "unsafe",
            "simulation from X0, replayed with the reference evaluator",
            *cex,
            deadline.elapsed(),
        )
    bounded = polytopes(
        policy,
        plant,
        init,
        safe,
        _FOREVER_STEPS,
        deadline=deadline,
        progress=progress,
        keep_sets=keep_sets,
    )
    if bounded.status == "unsafe":
        return replace(bounded, seconds=deadline.elapsed())
    steps = _FOREVER_STEPS if bounded.status == "safe" else bounded.step or 0
    tail = (
        f"; safe for the first {steps} steps (bounded horizon proved by polytopes)"
        if steps
        else "; no bounded horizon could be proved either"
    )
    return ClosedLoopResult(
        "unknown",
        bounded.method,
        None,
        steps,
        f"no forward-invariant polytope found: {why}{tail}",
        deadline.elapsed(),
        stats=bounded.stats,
        sets=bounded.sets,
    )


def _require_bounded(policy: Policy, plant: Plant, safe: Formula) -> None:
    """PlantError unless safe ∩ {C x + d in the domain} is bounded (an invariant polytope
    must fit inside it): every state bounded above and below, by LPs over each case of the
    safe set in a box of ±1e12 (a bad-input check, not a proof: the invariant's own checks
    are the proof)."""
    n = plant.n
    lo_d = np.array([-np.inf if i.low is None else i.low for i in policy.inputs])
    hi_d = np.array([np.inf if i.high is None else i.high for i in policy.inputs])
    rows = [(plant.C[r], hi_d[r] - plant.d[r]) for r in range(len(lo_d)) if np.isfinite(hi_d[r])]
    rows += [(-plant.C[r], plant.d[r] - lo_d[r]) for r in range(len(lo_d)) if np.isfinite(lo_d[r])]
    big = 1e12
    for case in cases(state_policy(plant), nnf(safe)):
        G = [a for a, _ in rows] + [
            np.array([float(dict(row.x).get(i, 0)) for i in range(n)]) for row in case.rows
        ]
        g = [b for _, b in rows] + [-float(row.const) for row in case.rows]
        G_arr, g_arr = np.array(G).reshape(-1, n), np.array(g)
        box = np.full(n, big)
        empty = slack_lp(G_arr, g_arr, -box, box) if len(G_arr) else None
        if empty is not None and maximize([empty.lp])[0].bound < 0:
            continue
        for i in range(n):
            for sign in (1.0, -1.0):
                c = np.zeros(n)
                c[i] = sign
                (sol,) = maximize([LP(c, G_arr, g_arr, -box, box)])
                if not sol.value < big / 2:
                    side = "above" if sign > 0 else "below"
                    raise PlantError(
                        f"--horizon inf needs a bounded safe set: {plant.state[i]} is "
                        f"unbounded {side} in the safe set and the policy's domain; bound it "
                        "in --safe"
                    )
