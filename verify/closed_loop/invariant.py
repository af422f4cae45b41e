"""Safety forever (``--horizon inf``): a forward-invariant polytope S = {x : D x ≤ h}.

S proves that no trajectory from X0 ever leaves the safe set when
  X0 ⊆ S,   S ⊆ safe,   C x + d ∈ domain for every x ∈ S,   and f(S) ⊆ S,
where f is the closed loop with the float64 controller: then every state stays in S by
induction. Each inclusion is checked rigorously: X0 ⊆ S and f(S) ⊆ S by supports of every
direction of D over X0 and over every piece of f(S) (``pieces.step``: one piece per leaf
cell and clip piece of S, rounding bounded, tanh_affine enclosed), S ⊆ safe by an LP per
unsafe case, the domain by supports of the observation.

Candidates come from the forward reach: S₀ is the template hull of X0 and
S_{k+1} = S_k ∪ f(S_k) in the template, the growth extrapolated (h += (1 + wₖ)·growth,
wₖ = 0, 0, 1, 2, 4, ...) so that a contracting loop reaches an inductive set in a few rounds
instead of in the limit. The template directions are ±eᵢ, ±eᵢ ± eⱼ (up to 6 states) and,
where a leaf's linearized closed loop has a stable equilibrium inside its own region, a
polygon of directions fitted to a Lyapunov level set of that mode (x − x_e)ᵀP(x − x_e),
Mᵀ P M − P = −I, in which the mode contracts in every direction.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from icct.ir import Policy

from ..expressions import Formula
from ..plants import Plant
from .common import ClosedLoopResult, Deadline
from .pieces import Affine, Loop, Piece, obs_ranges, step, supports
from .polytopes import Progress, domain_bounds, unsafe_rows, unsafe_witness
from .templates import invariant_template

METHOD = (
    "invariant: a forward-invariant template polytope checked by LPs per leaf piece "
    "(rigorous bounds), exact rational plant, float64 controller"
)
MAX_ROUNDS = 60


def find_invariant(
    policy: Policy,
    plant: Plant,
    init: tuple[np.ndarray, np.ndarray],
    safe: Formula,
    *,
    deadline: Deadline,
    progress: Progress | None = None,
) -> ClosedLoopResult | str:
    """A "safe" result carrying the invariant ({"A", "b"} over the plant state), or the
    reason none was found."""
    start = time.perf_counter()
    plant = plant.bind(policy)
    loop = Loop(policy, plant)
    bad = unsafe_rows(plant, safe)
    D = invariant_template(policy, plant)
    n = plant.n
    f = Affine(D, np.zeros(len(D)), np.zeros(len(D)))
    x0 = Piece.box(*init)
    h = supports([(x0, f)])[0]
    d_lo, d_hi, bounded = domain_bounds(policy)
    growth = np.zeros(len(D))
    for rnd in range(MAX_ROUNDS):
        if deadline.passed():
            return f"timeout after {rnd} rounds of the invariant search"
        S = Piece(
            D[2 * n :], h[2 * n :], -h[n : 2 * n], h[:n], np.eye(n), np.zeros(n), np.zeros(n), 0
        )
        if unsafe_witness([S], bad, n) is not None:
            return (
                f"the candidate of round {rnd} leaves the safe set (the reach hull in "
                "the template is not inside it)"
            )
        ((zl, zh),) = obs_ranges(loop, [S])
        if (bounded & ((zl < d_lo) | (zh > d_hi))).any():
            return (
                f"the candidate of round {rnd} leaves the policy's domain (its "
                "observations are not all inside it)"
            )
        succ = step(loop, [S], [(zl, zh)])
        sup = (
            np.max(np.array(supports([(s.piece, f) for s in succ])), axis=0)
            if succ
            else np.full(len(D), -np.inf)
        )
        if progress is not None:
            progress(rnd + 1, MAX_ROUNDS, len(succ), time.perf_counter() - start)
        if (sup <= h).all():
            result = ClosedLoopResult("safe", METHOD, None, None, None, time.perf_counter() - start)
            return replace(result, invariant={"A": D.tolist(), "b": h.tolist()}, sets=[[S]])
        new = np.maximum(sup - h, 0.0)
        weight = 0.0 if rnd < 2 else 2.0 ** (rnd - 3)
        growth = np.maximum(growth * 0.5, new)
        h = h + new + weight * growth
    return f"no inductive set within {MAX_ROUNDS} rounds of the forward iteration"
