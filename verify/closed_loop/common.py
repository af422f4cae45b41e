"""What every closed-loop method shares: the question, the answer, and float64 replay.

Question: from every initial state in a box X0, do the states x_0..x_N satisfy SAFE (linear
constraints over the plant's state names), with every observation fed to the controller
(steps 0..N-1) inside the policy's declared domain (where the controller is specified)?
The model checked is the real-arithmetic plant (its float64 matrices taken as the exact
rationals they store) driven by the float64 controller: each observation is the double
nearest C x + d, the tree is the reference evaluator's. A violation is reported only after
its initial state, a double, is simulated in float64 (``Plant.simulate``, the reference
evaluator as controller) and that trajectory violates: the trajectory is the counterexample.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any, Literal

import numpy as np

from icct.ir import ConstantLeaf, Input, Output, Policy, in_domain
from icct.specs import parse_box

from ..expressions import ActionIs, And, Const, Formula, Not, Or, holds, nnf, parse
from ..plants import Plant, PlantError

Status = Literal["safe", "unsafe", "unknown"]


@dataclass(frozen=True)
class ClosedLoopResult:
    """A verdict, how it was reached, and (unsafe) the replayed float64 trajectory."""

    status: Status
    method: str
    trajectory: np.ndarray | None  # (k+1, n) states x_0..x_k, x_k the first violation
    step: int | None  # first violating step (unsafe), or the step that stayed open (unknown)
    reason: str | None
    seconds: float
    stats: tuple[Any, ...] = field(default=(), compare=False, repr=False)  # per step
    sets: list[Any] | None = field(default=None, compare=False, repr=False)  # for pictures
    invariant: Any = field(default=None, compare=False)  # horizon inf: {"A", "b"}


def state_policy(plant: Plant) -> Policy:
    """A one-leaf policy whose inputs are the plant's states: the name table for parsing."""
    name = "_".join(("out", *plant.state))
    return Policy(
        name="state",
        inputs=tuple(Input(s) for s in plant.state),
        outputs=(Output(name),),
        nodes=(ConstantLeaf((0.0,)),),
    )


def parse_safe(plant: Plant, text: str) -> Formula:
    """The safe set, in the property language over the plant's state names."""
    return parse(state_policy(plant), text, where="--safe", allow={"x"})


def parse_init(plant: Plant, spec: str) -> tuple[np.ndarray, np.ndarray]:
    """``name=lo:hi,...`` for every state (closed, finite)."""
    box = parse_box(state_policy(plant), spec)
    missing = [s for s in plant.state if s not in box]
    if missing:
        raise PlantError(f"--init: give bounds for every state (missing: {', '.join(missing)})")
    lo = np.array([box[s][0] if box[s][0] is not None else -math.inf for s in plant.state])
    hi = np.array([box[s][1] if box[s][1] is not None else math.inf for s in plant.state])
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()) or (lo > hi).any():
        raise PlantError("--init: every state needs finite bounds lo <= hi")
    return lo, hi


def first_violation(
    policy: Policy, plant: Plant, safe: Formula, xs: np.ndarray
) -> tuple[int, str] | None:
    """The first step of a float64 trajectory that is unsafe (exactly, on its doubles) or
    whose observation leaves the policy's domain, with what went wrong."""
    for k, x in enumerate(xs):
        if not holds(safe, {("x", i): Fraction(float(v)) for i, v in enumerate(x)}):
            return k, f"state at step {k} is outside the safe set"
        if k < len(xs) - 1 and not in_domain(policy, plant.observe(x)):
            return k, f"observation at step {k} is outside the policy's domain"
    return None


def replay(
    policy: Policy, plant: Plant, safe: Formula, x0: Sequence[float], horizon: int
) -> tuple[np.ndarray, int, str] | None:
    """The float64 trajectory from x0 up to its first violation, the step and what went
    wrong; None when it stays safe and in the domain for ``horizon`` steps."""
    xs = plant.simulate(policy, x0, horizon)
    found = first_violation(policy, plant, safe, xs)
    if found is None:
        return None
    return xs[: found[0] + 1], found[0], found[1]


def falsify(
    policy: Policy,
    plant: Plant,
    init: tuple[np.ndarray, np.ndarray],
    safe: Formula,
    horizon: int,
    samples: int = 64,
    seed: int = 0,
    extra: Sequence[np.ndarray] = (),
) -> tuple[np.ndarray, int, str] | None:
    """A violating float64 trajectory from the centre, the corners (up to 256), ``extra``
    points or random points of X0 (plant bound), or None: cheap, and exact when it finds one.

    All starts are simulated together (``Plant.simulate_many``); the first that violates is
    simulated again alone (``replay``), and that trajectory is the one reported."""
    lo, hi = (np.asarray(a, float) for a in init)
    corners = [
        np.where(np.array(bits, bool), hi, lo)
        for bits in itertools.islice(itertools.product((0, 1), repeat=plant.n), 256)
    ]
    rng = np.random.default_rng(seed)
    starts = np.clip(
        np.array([(lo + hi) / 2, *corners, *extra, *rng.uniform(lo, hi, (samples, plant.n))]),
        lo,
        hi,
    )
    for k in candidates(policy, plant, safe, plant.simulate_many(policy, starts, horizon)):
        found = replay(policy, plant, safe, starts[k], horizon)
        if found is not None:
            return found[0], found[1], found[2] + " (simulated in float64)"
    return None


def candidates(policy: Policy, plant: Plant, safe: Formula, trajs: np.ndarray) -> list[int]:
    """Indices of the trajectories (B, N+1, n) that leave the safe set or whose observation
    leaves the domain, by a float screen (exactness comes from ``replay``)."""
    B, steps = trajs.shape[0], trajs.shape[1]
    bad = np.zeros(B, dtype=bool)
    flat = trajs.reshape(-1, plant.n)
    bad |= ~satisfied(nnf(safe), flat).reshape(B, steps).all(axis=1)
    if steps > 1:
        obs = trajs[:, :-1].reshape(-1, plant.n) @ plant.C.T + plant.d
        bad |= ~np.asarray(in_domain(policy, obs)).reshape(B, steps - 1).all(axis=1)
    return [int(k) for k in np.flatnonzero(bad)]


def satisfied(f: Formula, X: np.ndarray, slack: float = 1e-9) -> np.ndarray:
    """A float screen of ``f`` on many states: False where it fails or nearly fails (within
    ``slack`` relative), so exact checks run only on those."""
    if isinstance(f, Const):
        return np.full(len(X), f.value)
    if isinstance(f, Not):
        return np.ones(len(X), dtype=bool)  # (NNF input never has Not; be conservative)
    if isinstance(f, And):
        out = np.ones(len(X), dtype=bool)
        for a in f.args:
            out &= satisfied(a, X, slack)
        return out
    if isinstance(f, Or):
        out = np.zeros(len(X), dtype=bool)
        for a in f.args:
            out |= satisfied(a, X, slack)
        return out
    if isinstance(f, ActionIs):
        return np.ones(len(X), dtype=bool)
    v = np.full(len(X), float(f.lin.const))
    scale = np.full(len(X), abs(float(f.lin.const)))
    for (_, i), c in f.lin.terms:
        v += float(c) * X[:, i]
        scale += abs(float(c)) * np.abs(X[:, i])
    with np.errstate(invalid="ignore"):
        ok = v < -slack * (scale + 1.0)
    return ok & np.isfinite(v) if f.op != "==" else np.zeros(len(X), dtype=bool)


class Deadline:
    """The wall-clock budget of one command: every method asks it before each step."""

    def __init__(self, seconds: float) -> None:
        self.start = time.perf_counter()
        self.end = self.start + seconds

    def left(self) -> float:
        return self.end - time.perf_counter()

    def passed(self) -> bool:
        return time.perf_counter() >= self.end

    def elapsed(self) -> float:
        return time.perf_counter() - self.start
