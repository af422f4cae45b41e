"""Each leaf's closed loop as an affine mode x⁺ = M x + e, and the rest point it holds.

A tree with linear leaves on a linear plant is piecewise affine: on leaf l's region the
loop is x⁺ = M_l x + e_l, with the output transform linearized at leaf value 0 (identity:
exact; clip: slope 1, unsaturated; tanh_affine: slope (high − low)/2, offset (low +
high)/2). Numpy only, so the reachability templates (``closed_loop.templates``) can use the
modes without loading the Lyapunov solvers (``lyapunov.py``: cvxpy, python-control).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from icct.ir import Policy, Transform

from .plants import Plant
from .regions import regions


@dataclass(frozen=True)
class Mode:
    """One leaf's closed loop x⁺ = M x + e (transforms linearized at u = 0)."""

    leaf: int
    M: np.ndarray
    e: np.ndarray
    gain: np.ndarray  # u ≈ gain·x + offset, in state coordinates
    offset: np.ndarray
    lo: np.ndarray  # the leaf's region (observation space, float bounds)
    hi: np.ndarray


def _slope(t: Transform) -> tuple[float, float]:
    if t.kind == "tanh_affine":
        low, high = t.ends()
        return 0.5 * (high - low), 0.5 * (low + high)
    return 1.0, 0.0


def modes(policy: Policy, plant: Plant) -> list[Mode]:
    """The closed-loop mode of every leaf reachable in the declared domain."""
    plant = plant.bind(policy)
    R = regions(policy)
    out = []
    for r in range(len(R)):
        s = np.array([_slope(o.transform) for o in policy.outputs])
        gain = (s[:, :1] * R.coef[r]) @ plant.C
        offset = s[:, 0] * (R.bias[r] + R.coef[r] @ plant.d) + s[:, 1]
        out.append(
            Mode(
                int(R.leaf[r]),
                plant.A + plant.B @ gain,
                plant.c + plant.B @ offset,
                gain,
                offset,
                R.lo[r],
                R.hi[r],
            )
        )
    return out


def equilibrium_mode(policy: Policy, plant: Plant) -> tuple[np.ndarray, np.ndarray] | None:
    """The closed-loop matrix M and equilibrium x_e = (I − M)⁻¹ e of the first leaf mode
    whose equilibrium lies in its own region and which is stable (spectral radius < 1), or
    None. The rest point the loop can converge to."""
    plant = plant.bind(policy)
    for m in modes(policy, plant):
        try:
            x_e = np.linalg.solve(np.eye(plant.n) - m.M, m.e)
        except np.linalg.LinAlgError:
            continue
        z = plant.observe(x_e)
        if not (np.all(z >= m.lo) and np.all(z <= m.hi)):
            continue
        if np.max(np.abs(np.linalg.eigvals(m.M))) < 1:
            return m.M, x_e
    return None
