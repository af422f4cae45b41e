"""Template directions: the normals of the polyhedra that reachable sets are merged into
(``polytopes.hull``) and that invariants are searched in (``invariant.py``).

A template polyhedron {x : D x ≤ h} is as tight as its directions D fit the sets it holds.
Box and octagon directions fit sets that stay aligned with the axes; a closed loop that
rotates its states (an oscillating mode) turns a set away from them, and every merge into
a fixed octagon then gives back a larger set, step after step. The directions here follow
the loop's own leaf modes (``verify.modes``, tanh_affine replaced by its slope at 0):
for each complex eigenvalue pair of a mode, a polygon of directions in that pair's real
invariant plane (its real Jordan coordinates, in which the mode is a scaled rotation, so
rotating a set keeps its polygon hull nearly as tight); for each real eigenvalue, its left
eigenvector, along which the mode only scales. The directions change how tight the
analysis is, never whether it is sound: every support is a rigorous LP bound.
"""

from __future__ import annotations

import itertools
import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from icct.ir import Policy

from ..lp import VERTEX_DIM
from ..plants import Plant

MODE_POLYGON = 8  # directions per complex eigenvalue pair of a leaf mode
MODE_LEAVES = 8  # a merge takes the mode directions of at most this many leaves
_LYAPUNOV_DIRECTIONS = 24  # in the plane of a 2-state plant


def directions(n: int) -> np.ndarray:
    """Box and octagon directions: ±eᵢ (first), then ±eᵢ ± eⱼ for up to 6 states."""
    eye = np.eye(n)
    rows = [*eye, *(-eye)]
    if n <= 6:
        for i, j in itertools.combinations(range(n), 2):
            for si, sj in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
                v = np.zeros(n)
                v[i], v[j] = si, sj
                rows.append(v)
    return np.array(rows)


def mode_directions(
    policy: Policy, plant: Plant, polygon: int = MODE_POLYGON
) -> dict[int, np.ndarray]:
    """Per leaf (node id), directions that follow its mode's eigenvectors (see the
    module), each scaled to largest entry 1."""
    from ..modes import modes

    n = plant.n
    angles = np.linspace(0, 2 * math.pi, polygon, endpoint=False)
    out: dict[int, np.ndarray] = {}
    for m in modes(policy, plant):
        rows: list[np.ndarray] = []
        try:  # left eigenvectors u: uᴴ M = λ uᴴ, so z = uᴴ x moves as z⁺ = λ z
            w, left = scipy.linalg.eig(m.M, left=True, right=False)
        except (np.linalg.LinAlgError, ValueError):
            continue
        for k, lam in enumerate(w):
            u = left[:, k]
            if lam.imag > 0:  # one of each conjugate pair: a polygon in its plane
                rows += [math.cos(a) * u.real + math.sin(a) * u.imag for a in angles]
            elif lam.imag == 0:
                rows += [u.real, -u.real]
        good = [r / np.abs(r).max() for r in rows if np.isfinite(r).all() and np.abs(r).max() > 0]
        out[m.leaf] = np.array(good).reshape(len(good), n)
    return out


@dataclass(frozen=True)
class ReachTemplate:
    """The directions reachable sets are merged in: box and octagon (``base``, ±eᵢ first),
    and the mode directions of the leaves the merged pieces came through."""

    base: np.ndarray
    modes: dict[int, np.ndarray]

    def rows(self, leaves: Sequence[int | None]) -> np.ndarray:
        """``base`` and the directions of the ``MODE_LEAVES`` leaves most pieces came
        through (ties: the lower leaf id), so a large tree's template stays small."""
        count = Counter(leaf for leaf in leaves if leaf is not None and leaf in self.modes)
        chosen = sorted(count, key=lambda leaf: (-count[leaf], leaf))[:MODE_LEAVES]
        return np.vstack([self.base, *(self.modes[leaf] for leaf in chosen)])


def reach_template(policy: Policy, plant: Plant) -> ReachTemplate:
    """Box, octagon and, for plants of at most ``lp.VERTEX_DIM`` states (whose supports come
    from vertices, cheap in many directions), the modes' directions; a larger plant's
    supports are LPs, one per direction and piece, so its template stays box and octagon."""
    small = plant.n <= VERTEX_DIM
    return ReachTemplate(directions(plant.n), mode_directions(policy, plant) if small else {})


def lyapunov_directions(policy: Policy, plant: Plant) -> np.ndarray:
    """Directions of a polygon around a Lyapunov level set of the leaf mode that holds its
    own equilibrium (empty when there is none, or it is not stable)."""
    from ..modes import equilibrium_mode

    found = equilibrium_mode(policy, plant)
    if found is None:
        return np.zeros((0, plant.n))
    M, _ = found
    try:
        P = scipy.linalg.solve_discrete_lyapunov(M.T, np.eye(plant.n))
        L = np.linalg.cholesky((P + P.T) / 2)
    except (np.linalg.LinAlgError, ValueError):
        return np.zeros((0, plant.n))
    n = plant.n
    if n == 2:
        angles = np.linspace(0, 2 * math.pi, _LYAPUNOV_DIRECTIONS, endpoint=False)
        unit = np.column_stack([np.cos(angles), np.sin(angles)])
    else:
        unit = directions(n)
        unit = unit / np.linalg.norm(unit, axis=1, keepdims=True)
    rows = unit @ L.T  # u·ζ with ζ = Lᵀ x: the level set is the unit ball in ζ
    return rows / np.abs(rows).max(axis=1, keepdims=True)


def invariant_template(policy: Policy, plant: Plant) -> np.ndarray:
    """The directions invariants are searched in: box, octagon, a Lyapunov level set's."""
    return np.vstack([directions(plant.n), lyapunov_directions(policy, plant)])
