"""Per-leaf linear analysis and Lyapunov stability certificates of the closed loop.

Each leaf l gives the plant an affine feedback, so the closed loop is piecewise affine:
x⁺ = M_l x + e_l on the leaf's region. The transform is linearized at leaf value 0
(identity: exact; clip: slope 1, unsaturated; tanh_affine: slope (high − low)/2, offset
(low + high)/2), so for clip and tanh_affine the modes are the small-signal model, and
every result says so. These are numerical (floating-point SDP / eigenvalue) results, not
exact proofs: a certificate is accepted only after its LMIs are re-checked independently
by the eigenvalues of the residual matrices (tolerance ``TOL``).

- ``leaf_analysis``: each mode's poles (python-control), its equilibrium and whether it lies
  in the leaf's region, against an LQR gain for the same plant.
- ``common_lyapunov``: P ≻ 0 with M_lᵀ P M_l − P ≺ 0 for every mode: the linear parts are
  exponentially stable under arbitrary switching (offsets e_l not covered).
- ``piecewise_lyapunov``: V_l(x̃) = [x̃;1]ᵀ P_l [x̃;1] on each leaf's region (needs C = I)
  in coordinates x̃ = x − x_e shifted to the equilibrium x_e of the stable leaf mode that
  holds it (``equilibrium_mode``; leaf offsets make it differ from the origin), with the
  S-procedure on the box regions for V_l ≥ |x̃|² and V_j(x̃⁺) ≤ V_l(x̃) − β|x̃|² for x in
  region l with x⁺ in region j: every trajectory that stays in the domain converges
  exponentially to x_e. Without such an equilibrium the answer is "not certified" with
  that reason: the loop has no rest point.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import cvxpy as cp
import numpy as np

from icct.ir import Policy, leaf_index

from .modes import Mode, equilibrium_mode, modes
from .plants import Plant, PlantError

TOL = 1e-7  # accepted negative eigenvalue of a residual (numerical certificate)


@dataclass(frozen=True)
class LeafAnalysis:
    leaf: int
    poles: np.ndarray
    stable: bool  # every pole strictly inside the unit circle
    equilibrium: np.ndarray | None  # None when I − M is singular
    inside: bool  # the equilibrium's observation reaches this leaf
    gain_vs_lqr: float  # ‖gain − (−K_lqr)‖ / ‖K_lqr‖


@dataclass(frozen=True)
class PlantAnalysis:
    leaves: list[LeafAnalysis]
    lqr_gain: np.ndarray  # u = −K x
    lqr_poles: np.ndarray
    method: str


@dataclass(frozen=True)
class Certificate:
    status: str  # "certified" | "not certified" | "not applicable"
    method: str
    proves: str
    region: str
    P: list[np.ndarray] | None
    min_eigenvalue: float | None  # smallest eigenvalue over the re-checked LMIs
    reason: str | None = None


def _method(policy: Policy) -> str:
    kinds = {o.transform.kind for o in policy.outputs}
    return (
        "exact piecewise-affine modes"
        if kinds <= {"identity"}
        else "modes linearized at leaf value 0 ("
        + ", ".join(sorted(kinds - {"identity"}))
        + " replaced by its slope)"
    )


def leaf_analysis(
    policy: Policy, plant: Plant, Q: np.ndarray | None = None, R: np.ndarray | None = None
) -> PlantAnalysis:
    """Poles and equilibrium of each leaf's closed loop, compared with discrete LQR (Q, R
    default identity)."""
    plant = plant.bind(policy)
    Q = np.eye(plant.n) if Q is None else Q
    R = np.eye(plant.B.shape[1]) if R is None else R
    K, _, lqr_poles = control.dlqr(plant.A, plant.B, Q, R)
    dt = True if plant.dt is None else plant.dt
    out = []
    for m in modes(policy, plant):
        poles = control.ss(m.M, plant.B, np.eye(plant.n), 0, dt).poles()
        try:
            eq = np.linalg.solve(np.eye(plant.n) - m.M, m.e)
        except np.linalg.LinAlgError:
            eq = None
        inside = eq is not None and bool(leaf_index(policy, plant.observe(eq)) == m.leaf)
        diff = float(np.linalg.norm(m.gain + K)) / max(float(np.linalg.norm(K)), 1e-300)
        out.append(LeafAnalysis(m.leaf, poles, bool(np.all(np.abs(poles) < 1)), eq, inside, diff))
    return PlantAnalysis(out, np.asarray(K), np.asarray(lqr_poles), _method(policy))


def _solve(problem: cp.Problem) -> str | None:
    for solver in ("CLARABEL", "SCS"):
        try:
            problem.solve(solver=solver)
        except cp.error.SolverError:
            continue
        if problem.status in ("optimal", "optimal_inaccurate"):
            return solver
    return None


def _min_eig(S: np.ndarray) -> float:
    return float(np.linalg.eigvalsh((S + S.T) / 2).min())


def common_lyapunov(matrices: list[np.ndarray], *, decay: float = 1e-4) -> Certificate:
    """P ⪰ I with Mᵀ P M − P ⪯ −decay·I for every M, re-checked by eigenvalues."""
    n = matrices[0].shape[0]
    method = "common quadratic Lyapunov function, LMI (cvxpy)"
    proves = (
        "x⁺ = M_σ x is exponentially stable under arbitrary switching among the modes"
        " (affine offsets not covered)"
    )
    P = cp.Variable((n, n), symmetric=True)
    cons = [P >> np.eye(n)] + [M.T @ P @ M - P << -decay * np.eye(n) for M in matrices]
    solver = _solve(cp.Problem(cp.Minimize(0), cons))
    if solver is None or P.value is None:
        return Certificate(
            "not certified",
            method,
            proves,
            "whole state space",
            None,
            None,
            "the LMI is infeasible (or the solvers failed)",
        )
    Pv = (P.value + P.value.T) / 2
    worst = min(
        [_min_eig(Pv - np.eye(n) * 0.999)] + [_min_eig(Pv - M.T @ Pv @ M) for M in matrices]
    )
    ok = (
        worst >= -TOL
        and _min_eig(Pv) > 0
        and all(_min_eig(Pv - M.T @ Pv @ M) > 0 for M in matrices)
    )
    return Certificate(
        "certified" if ok else "not certified",
        f"{method} with {solver}",
        proves,
        "whole state space",
        [Pv],
        worst,
        None if ok else "the solver's P fails the eigenvalue re-check",
    )


def _box_quadratics(lo: np.ndarray, hi: np.ndarray) -> list[np.ndarray]:
    """(x_k − lo_k)(hi_k − x_k) ≥ 0 as [x;1]ᵀ Q_k [x;1] ≥ 0."""
    n = len(lo)
    out = []
    for k in range(n):
        Q = np.zeros((n + 1, n + 1))
        Q[k, k] = -1.0
        Q[k, n] = Q[n, k] = (lo[k] + hi[k]) / 2
        Q[n, n] = -lo[k] * hi[k]
        out.append(Q)
    return out


def piecewise_lyapunov(policy: Policy, plant: Plant, *, decay: float = 1e-4) -> Certificate:
    """Piecewise-quadratic Lyapunov function over the leaf regions (S-procedure)."""
    plant = plant.bind(policy)
    method = "piecewise-quadratic Lyapunov function, S-procedure over leaf regions (cvxpy); "
    method += _method(policy)
    region = "the policy's declared domain (C = I: regions in state space)"
    proves = (
        "every closed-loop trajectory that stays in the domain converges exponentially "
        "to its equilibrium"
    )

    def na(reason: str) -> Certificate:
        return Certificate("not applicable", method, proves, region, None, None, reason)

    if not (np.array_equal(plant.C, np.eye(plant.n)) and not plant.d.any()):
        return na("needs the observation to be the state (C = I, d = 0)")
    ms = modes(policy, plant)
    if any(not (np.isfinite(m.lo).all() and np.isfinite(m.hi).all()) for m in ms):
        return na("needs a bounded domain")
    found = equilibrium_mode(policy, plant)
    if found is None:
        return Certificate(
            "not certified",
            method,
            proves,
            region,
            None,
            None,
            "no leaf's closed loop is stable with its equilibrium inside its "
            "own region: the loop has no rest point to converge to",
        )
    x_e = found[1]
    proves = (
        "every closed-loop trajectory that stays in the domain converges exponentially "
        f"to the equilibrium x_e = ({', '.join(format(v, '.6g') for v in x_e)})"
    )
    # shift to the equilibrium: x̃ = x − x_e, x̃⁺ = M x̃ + (M x_e + e − x_e), regions shifted
    ms = [
        Mode(m.leaf, m.M, m.M @ x_e + m.e - x_e, m.gain, m.offset, m.lo - x_e, m.hi - x_e)
        for m in ms
    ]
    n1 = plant.n + 1
    E = np.zeros((n1, n1))
    E[: plant.n, : plant.n] = np.eye(plant.n)
    bars = []
    for m in ms:
        Ab = np.eye(n1)
        Ab[: plant.n, : plant.n], Ab[: plant.n, plant.n] = m.M, m.e
        bars.append(Ab)
    Qs = [_box_quadratics(m.lo, m.hi) for m in ms]
    Ps = [cp.Variable((n1, n1), symmetric=True) for _ in ms]
    # each LMI as (i, j or None, S-procedure quadratics, their multipliers): P_i − E − Σ τ Q
    # for V_i ≥ |x̃|², P_i − Āᵀ P_j Ā − βE − Σ τ Q for the decrease from region i into j
    cons = []
    lmis: list[tuple[int, int | None, list[np.ndarray], cp.Variable]] = []

    def s_term(quads: list[np.ndarray]) -> tuple[cp.Expression, cp.Variable]:
        tau = cp.Variable(len(quads), nonneg=True)
        return sum(tau[k] * q for k, q in enumerate(quads)), tau

    for i in range(len(ms)):
        term, tau = s_term(Qs[i])
        cons.append(Ps[i] - E - term >> 0)
        lmis.append((i, None, Qs[i], tau))
        for j in range(len(ms)):
            A = bars[i]
            quads = Qs[i] + [A.T @ q @ A for q in Qs[j]]
            term, tau = s_term(quads)
            cons.append(Ps[i] - A.T @ Ps[j] @ A - decay * E - term >> 0)
            lmis.append((i, j, quads, tau))
    solver = _solve(cp.Problem(cp.Minimize(0), cons))
    values = [P.value for P in Ps]
    if solver is None or any(v is None for v in values) or any(t.value is None for *_, t in lmis):
        return Certificate(
            "not certified",
            method,
            proves,
            region,
            None,
            None,
            "the LMIs are infeasible (or the solvers failed)",
        )
    P_vals = [np.asarray(v) for v in values]

    def residual(i: int, j: int | None, quads: list[np.ndarray], tau: np.ndarray) -> np.ndarray:
        rest = P_vals[i] - (E if j is None else bars[i].T @ P_vals[j] @ bars[i] + decay * E)
        return rest - sum((t * q for t, q in zip(tau, quads, strict=True)), np.zeros_like(E))

    worst = min(_min_eig(residual(i, j, q, np.asarray(t.value))) for i, j, q, t in lmis)
    negative = min(float(np.asarray(t.value).min()) for *_, t in lmis)
    ok = worst >= -TOL and negative >= -TOL
    return Certificate(
        "certified" if ok else "not certified",
        method + f" with {solver}",
        proves,
        region,
        P_vals,
        worst,
        None if ok else "the solver's solution fails the eigenvalue re-check",
    )


def stability(policy: Policy, plant: Plant) -> Certificate:
    """A common quadratic certificate for the modes, else a piecewise-quadratic one."""
    ms = modes(policy, plant)
    if not ms:
        raise PlantError("the policy has no reachable leaf")
    common = common_lyapunov([m.M for m in ms])
    if common.status == "certified":
        return common
    return piecewise_lyapunov(policy, plant)
