"""Plant models for closed-loop analysis: x⁺ = A x + B u + c, observed as obs = C x + d.

``u`` is the vector of the policy's deployed outputs (B's columns, named ``controls``) and
``obs`` the policy's inputs (C's rows, named ``observations``). A plant comes from a
python-control state-space system (a continuous one is discretized with zero-order hold
at ``dt``), from least squares on rollouts (``identify``, with the fit error), or from a
PLANT.toml file (``load_plant``). Matrices are float64; the verifiers take each entry as
the exact rational it stores, so the plant they reason about is exactly these matrices.
"""

from __future__ import annotations

import math
import tomllib
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import control
import numpy as np

from icct.errors import IcctError
from icct.files import read_bytes
from icct.ir import Policy, evaluate


class PlantError(IcctError, ValueError):
    """A plant file or model that cannot be used; the message names where."""


@dataclass(frozen=True)
class Plant:
    """A discrete-time affine plant with an affine observation map."""

    state: tuple[str, ...]
    A: np.ndarray  # (n, n)
    B: np.ndarray  # (n, m)
    c: np.ndarray  # (n,)
    C: np.ndarray  # (p, n)
    d: np.ndarray  # (p,)
    controls: tuple[str, ...] | None = None  # B's columns; None: the policy's outputs in order
    observations: tuple[str, ...] | None = None  # C's rows; None: the policy's inputs in order
    dt: float | None = None
    fit_error: float | None = None  # identified plants: max |residual| of the one-step fit

    def __post_init__(self) -> None:
        n = len(self.state)
        m = self.B.shape[1] if self.B.ndim == 2 else 0
        p = self.C.shape[0] if self.C.ndim == 2 else 0
        for key, shape in (("A", (n, n)), ("B", (n, m)), ("c", (n,)), ("C", (p, n)), ("d", (p,))):
            value = getattr(self, key)
            if value.shape != shape or 0 in shape:
                raise PlantError(
                    f"{key} has shape {value.shape}, expected {shape} "
                    f"for {n} states, {m} controls, {p} observations"
                )
            if not np.isfinite(value).all():
                raise PlantError(f"{key} has a non-finite entry")
            value.setflags(write=False)
        if len(set(self.state)) != n:
            raise PlantError("state names must be distinct")

    @property
    def n(self) -> int:
        return len(self.state)

    def bind(self, policy: Policy) -> Plant:
        """This plant with B's columns in the policy's output order and C's rows in its
        input order (PlantError when a name or a size does not match)."""
        if policy.is_discrete:
            raise PlantError(
                "closed-loop analysis needs a continuous policy (a discrete "
                "policy's action has no control vector)"
            )
        outs, ins = policy.output_names, policy.input_names
        cols = _order(
            self.controls, outs, self.B.shape[1], "controls", "B's columns", "the policy's outputs"
        )
        rows = _order(
            self.observations,
            ins,
            self.C.shape[0],
            "observations",
            "C's rows",
            "the policy's inputs",
        )
        return replace(
            self,
            B=self.B[:, cols].copy(),
            C=self.C[rows].copy(),
            d=self.d[rows].copy(),
            controls=outs,
            observations=ins,
        )

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One float64 step."""
        return self.A @ x + self.B @ u + self.c

    def observe(self, x: np.ndarray) -> np.ndarray:
        return self.C @ x + self.d

    def simulate(self, policy: Policy, x0: Sequence[float], steps: int) -> np.ndarray:
        """States x_0..x_steps in float64 with the reference evaluator as controller
        (the plant must be bound to the policy)."""
        xs = np.empty((steps + 1, self.n))
        xs[0] = np.asarray(x0, dtype=np.float64)
        for k in range(steps):
            u = np.atleast_1d(np.asarray(evaluate(policy, self.observe(xs[k])), dtype=float))
            xs[k + 1] = self.step(xs[k], u)
        return xs

    def simulate_many(self, policy: Policy, X0: np.ndarray, steps: int) -> np.ndarray:
        """Trajectories (B, steps+1, n) from many initial states at once: a fast screen.
        The matrix products are batched, so the rounding may differ from ``simulate`` in the
        last bits; a trajectory that matters is simulated again with ``simulate``."""
        X0 = np.atleast_2d(np.asarray(X0, dtype=np.float64))
        xs = np.empty((X0.shape[0], steps + 1, self.n))
        xs[:, 0] = X0
        with np.errstate(all="ignore"):
            for k in range(steps):
                obs = xs[:, k] @ self.C.T + self.d
                u = np.asarray(evaluate(policy, obs), dtype=float).reshape(len(X0), -1)
                xs[:, k + 1] = xs[:, k] @ self.A.T + u @ self.B.T + self.c
        return xs

    def to_statespace(self) -> control.StateSpace:
        """The plant as a discrete python-control system (without the affine terms)."""
        dt = True if self.dt is None else self.dt
        return control.ss(self.A, self.B, self.C, np.zeros((self.C.shape[0], self.B.shape[1])), dt)


def _order(
    names: tuple[str, ...] | None, want: tuple[str, ...], size: int, key: str, what: str, whose: str
) -> list[int]:
    if names is None:
        if size != len(want):
            raise PlantError(
                f"{what}: {size}, but {whose} are {len(want)} "
                f"({', '.join(want)}); name them with {key} = [...]"
            )
        return list(range(size))
    missing = [w for w in want if w not in names]
    extra = [nm for nm in names if nm not in want]
    if missing or extra or len(names) != len(want):
        raise PlantError(f"{key} {list(names)} do not match {whose} {list(want)}")
    return [names.index(w) for w in want]


def from_statespace(
    sys: control.StateSpace,
    state: Sequence[str],
    *,
    dt: float | None = None,
    c: Sequence[float] | np.ndarray | None = None,
    d: Sequence[float] | np.ndarray | None = None,
    controls: Sequence[str] | None = None,
    observations: Sequence[str] | None = None,
) -> Plant:
    """A plant from a python-control system: continuous ones are discretized (zero-order
    hold) at ``dt``, with the continuous affine term ``c`` discretized with them. The
    system's C is the observation map; a direct feed-through D ≠ 0 is refused."""
    A, B = np.asarray(sys.A, float), np.asarray(sys.B, float)
    C, D = np.asarray(sys.C, float), np.asarray(sys.D, float)
    if np.any(D != 0):
        raise PlantError("the observation must not depend on the control (D must be 0)")
    cv = np.zeros(A.shape[0]) if c is None else np.asarray(c, float)
    if sys.isctime():
        if dt is None or not dt > 0 or not math.isfinite(dt):
            raise PlantError("a continuous-time model needs a positive dt")
        ext = control.ss(A, np.column_stack([B, cv]), C, np.zeros((C.shape[0], B.shape[1] + 1)))
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            try:
                disc = control.c2d(ext, dt, method="zoh")
            except (RuntimeWarning, FloatingPointError, OverflowError, ValueError) as exc:
                raise PlantError(
                    f"discretizing the model at dt = {dt!r} fails ({exc}): "
                    "rescale it or give a discrete model"
                ) from None
        Ad, Bd = np.asarray(disc.A, float), np.asarray(disc.B, float)
        A, B, cv = Ad, Bd[:, :-1], Bd[:, -1]
    elif dt is None and sys.dt not in (True, None):
        dt = float(sys.dt)
    return Plant(
        tuple(state),
        A,
        B,
        cv,
        C,
        np.zeros(C.shape[0]) if d is None else np.asarray(d, float),
        None if controls is None else tuple(controls),
        None if observations is None else tuple(observations),
        dt,
    )


def identify(
    states: np.ndarray,
    controls: np.ndarray,
    next_states: np.ndarray,
    state: Sequence[str],
    *,
    dt: float | None = None,
    control_names: Sequence[str] | None = None,
) -> Plant:
    """Least-squares x⁺ ≈ A x + B u + c from transitions (rows), observed as the full state.

    ``fit_error`` is the largest absolute one-step residual on the data."""
    X, U, Y = (np.atleast_2d(np.asarray(a, float)) for a in (states, controls, next_states))
    if not X.shape[0] == U.shape[0] == Y.shape[0]:
        raise PlantError("states, controls and next_states need one row per transition")
    n, m = X.shape[1], U.shape[1]
    if X.shape[0] < n + m + 1:
        raise PlantError(
            f"{X.shape[0]} transitions cannot determine {n + m + 1} parameters per state"
        )
    Z = np.column_stack([X, U, np.ones(X.shape[0])])
    theta, *_ = np.linalg.lstsq(Z, Y, rcond=None)
    A, B, c = theta[:n].T, theta[n : n + m].T, theta[-1]
    err = float(np.max(np.abs(Z @ theta - Y)))
    return Plant(
        tuple(state),
        A.copy(),
        B.copy(),
        c.copy(),
        np.eye(n),
        np.zeros(n),
        None if control_names is None else tuple(control_names),
        None,
        dt,
        err,
    )


def rollouts(
    env: Any, steps: int, *, scale: float = 0.1, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Transitions (x, u, x⁺) of a gymnasium env under small random actions around its
    reset state (the operating point); episodes that end are reset."""
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    X, U, Y = [], [], []
    low, high = env.action_space.low, env.action_space.high
    for _ in range(steps):
        u = np.clip(scale * rng.uniform(low, high), low, high)
        nxt, _, terminated, truncated, _ = env.step(u)
        X.append(obs)
        U.append(u)
        Y.append(nxt)
        obs = env.reset()[0] if terminated or truncated else nxt
    return np.array(X), np.array(U), np.array(Y)


def load_plant(path: str | Path) -> Plant:
    """Read a PLANT.toml (keys: state, A, B, optional c, C, d, controls, observations, dt,
    continuous). PlantError naming the file and key on anything wrong."""
    where = str(path)
    try:
        doc = tomllib.loads(read_bytes(path).decode("utf-8"))
    except OSError as exc:
        raise PlantError(f"{where}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise PlantError(f"{where}: not a text file (not UTF-8)") from None
    except tomllib.TOMLDecodeError as exc:
        raise PlantError(f"{where}: not valid TOML: {exc}") from None
    try:
        return _plant(doc)
    except PlantError as exc:
        raise PlantError(f"{where}: {exc}") from None


_KEYS = {"state", "A", "B", "c", "C", "d", "controls", "observations", "dt", "continuous"}


def _plant(doc: dict[str, Any]) -> Plant:
    unknown = sorted(set(doc) - _KEYS)
    if unknown:
        raise PlantError(f"unknown key {unknown[0]!r}; keys are: {', '.join(sorted(_KEYS))}")
    for key in ("state", "A", "B"):
        if key not in doc:
            raise PlantError(f"missing key {key!r}")
    state = _names(doc, "state")
    n = len(state)
    A = _matrix(doc, "A", n, n)
    B = _matrix(doc, "B", n, None)
    c = _vector(doc, "c", n) if "c" in doc else np.zeros(n)
    C = _matrix(doc, "C", None, n) if "C" in doc else np.eye(n)
    d = _vector(doc, "d", C.shape[0]) if "d" in doc else np.zeros(C.shape[0])
    if "d" in doc and "C" not in doc and C.shape[0] != n:
        raise PlantError("d needs C")
    controls = _names(doc, "controls") if "controls" in doc else None
    observations = (
        _names(doc, "observations") if "observations" in doc else None if "C" in doc else state
    )
    continuous = doc.get("continuous", False)
    if not isinstance(continuous, bool):
        raise PlantError("continuous must be true or false")
    dt = doc.get("dt")
    if dt is not None and (
        isinstance(dt, bool)
        or not isinstance(dt, int | float)
        or not math.isfinite(dt)
        or not dt > 0
    ):
        raise PlantError(f"dt must be a positive number, got {dt!r}")
    if continuous and dt is None:
        raise PlantError("continuous = true needs dt (the sampling period, in seconds)")
    zero_d = np.zeros((C.shape[0], B.shape[1]))
    sys = (
        control.ss(A, B, C, zero_d)
        if continuous
        else control.ss(A, B, C, zero_d, True if dt is None else dt)
    )
    return from_statespace(
        sys,
        state,
        dt=None if dt is None else float(dt),
        c=c,
        d=d,
        controls=controls,
        observations=observations,
    )


def _names(doc: dict[str, Any], key: str) -> tuple[str, ...]:
    v = doc[key]
    if not isinstance(v, list) or not v or not all(isinstance(s, str) and s for s in v):
        raise PlantError(f"{key} must be a non-empty list of names")
    if len(set(v)) != len(v):
        raise PlantError(f"{key} has a repeated name")
    return tuple(v)


MAX_ENTRY = 1e100  # larger plant entries overflow any analysis (and any real plant)


def _number(x: Any, where: str) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
        raise PlantError(f"{where} must be a finite number, got {x!r}")
    if abs(x) > MAX_ENTRY:
        raise PlantError(
            f"{where} = {x!r} is beyond 1e100 in magnitude: rescale the model "
            "(its analyses would overflow)"
        )
    return float(x)


def _vector(doc: dict[str, Any], key: str, size: int) -> np.ndarray:
    v = doc[key]
    if not isinstance(v, list) or len(v) != size:
        raise PlantError(f"{key} must be a list of {size} numbers")
    return np.array([_number(x, f"{key}[{i}]") for i, x in enumerate(v)])


def _matrix(doc: dict[str, Any], key: str, rows: int | None, cols: int | None) -> np.ndarray:
    v = doc[key]
    if not isinstance(v, list) or not v or not all(isinstance(r, list) for r in v):
        raise PlantError(f"{key} must be a list of rows (lists of numbers)")
    width = len(v[0]) if cols is None else cols
    if (rows is not None and len(v) != rows) or any(len(r) != width for r in v) or width == 0:
        shape = f"{rows if rows is not None else 'k'} x {width if cols is not None else 'k'}"
        raise PlantError(
            f"{key} must be a {shape} matrix (got {len(v)} rows of lengths "
            f"{sorted({len(r) for r in v})})"
        )
    return np.array(
        [[_number(x, f"{key}[{i}][{j}]") for j, x in enumerate(r)] for i, r in enumerate(v)]
    )
