"""A property's verdict, and the replay every counterexample passes before it is reported."""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Literal

import numpy as np

from icct.ir import Box, Policy, evaluate, leaf_index

from .expressions import Var, holds, variables
from .properties import Property

Status = Literal["proved", "violated", "unknown"]


@dataclass(frozen=True)
class PropertyResult:
    """The verdict on one property, with a replayed counterexample when violated."""

    name: str
    status: Status
    method: str
    seconds: float
    counterexample: tuple[float, ...] | None = None
    leaf: int | None = None
    outputs: tuple[float, ...] | None = None  # deployed outputs at the counterexample
    action: str | None = None  # deployed action at the counterexample (discrete)
    reason: str | None = None  # why unknown, or a note (e.g. a vacuous proof)
    vacuous: bool = False  # proved only because no input of the domain meets the assumption


def replay_violation(
    policy: Policy, region: Box, prop: Property, x: tuple[float, ...]
) -> PropertyResult | None:
    """The counterexample's details when it really breaks ``prop`` in the region, else None:
    it must be finite, lie in the region, satisfy the assumption and break the guarantee in
    exact arithmetic on the reference evaluator's outputs (a non-finite output breaks any
    guarantee that mentions it)."""
    X = np.array(x, dtype=np.float64)
    if not np.isfinite(X).all() or not region.contains(X):
        return None
    env: dict[Var, Fraction] = {("x", i): Fraction(v) for i, v in enumerate(x)}
    if not holds(prop.assume, env):
        return None
    leaf = int(leaf_index(policy, X))
    used = variables(prop.guarantee)
    if policy.is_discrete:
        probs = evaluate(policy, X, raw=True)
        env.update({("p", k): Fraction(float(p)) for k, p in enumerate(probs)})
        action = int(evaluate(policy, X))
        if holds(prop.guarantee, env, action):
            return None
        assert policy.actions is not None  # a discrete policy names its actions
        return PropertyResult(
            prop.name, "violated", "", 0.0, x, leaf, action=policy.actions[action]
        )
    y = evaluate(policy, X)
    nonfinite = any(v[0] == "y" and not math.isfinite(y[v[1]]) for v in used)
    if not nonfinite:
        env.update({("y", j): Fraction(float(v)) for j, v in enumerate(y) if math.isfinite(v)})
        if holds(prop.guarantee, env):
            return None
    return PropertyResult(
        prop.name, "violated", "", 0.0, x, leaf, outputs=tuple(float(v) for v in y)
    )
