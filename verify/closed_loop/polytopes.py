"""Closed-loop reachability by polytopes (``method="polytopes"``): exact up to rounding for
trees whose outputs are identity or clip, a sound enclosure for tanh_affine.

From the initial box, every step maps each piece (``pieces.py``) through the leaf cells and
clip pieces it meets, so the reachable set is a union of affine images of polytopes with no
wrapping. Each step checks, by LPs with rigorous bounds, that every piece's states satisfy
the safe set and that its observations lie in the policy's declared domain (steps 0..N−1).
To keep the number of pieces bounded, pieces are merged into one template polyhedron (box,
octagon and the leaf modes' eigen-directions, ``templates.py``; supports by LP) when there
are more than ``max_pieces``, and a piece whose polytope has grown many rows is re-based
the same way. Rows tight at none of a piece's vertices are dropped first (``prune_rows``:
the set stays the same, the LPs get small, and fewer pieces reach the re-basing limit).
(Merging all pieces into one hull proved more precise on the examples than one hull per
leaf: fewer merges; the modes' directions took the cart-pole example from 67 proved steps
to 88 without splitting the initial box, and the pruning to all 100.) Pruning, the modes'
directions and 64 pieces need vertex enumeration to be cheap, so they apply to plants of
at most ``lp.VERTEX_DIM`` states; larger plants merge above 16 pieces in box and octagon
directions, every support an LP.

A check that fails yields a candidate: when the piece's base coordinates are still the
initial state, the LP's point is a concrete initial state and is simulated in float64 with
the reference evaluator; if that trajectory violates, it is the counterexample ("unsafe").
Otherwise the initial box is split in two along the input that matters most for the failed
check and each half is analysed again (refinement), until every part is proved, a
counterexample replays, or the time runs out ("unknown" with the number of steps proved for
the whole initial box).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from icct.ir import Policy

from ..expressions import Formula, nnf
from ..lp import VERTEX_DIM
from ..lp_properties import Case, cases
from ..plants import Plant
from .common import ClosedLoopResult, Deadline, falsify, replay, state_policy
from .pieces import (
    Affine,
    Loop,
    Piece,
    constrain,
    interval,
    nonempty,
    obs_ranges,
    prune_rows,
    step,
    supports,
    witness,
)
from .templates import ReachTemplate, reach_template

MAX_PIECES = 64  # merge above this many pieces, for plants of at most lp.VERTEX_DIM states
MAX_PIECES_LP = 16  # ... and above this many for larger plants, whose supports are all LPs
MAX_ROWS = 128  # a piece with more rows (added by leaf cells since its hull) is re-based
PRUNE_ROWS = 24  # a piece with more rows loses those tight at none of its vertices
MAX_DEPTH = 12  # halvings of the initial box
EXTRA_PIECES = 4  # pieces whose box normals join a hull's template
CARRIED_ROWS = 32  # rows of the largest piece carried into it
METHOD = (
    "polytopes: piecewise-affine reachability by LPs per leaf piece (rigorous bounds), "
    "exact rational plant, float64 controller (observations rounded, leaf rounding "
    "bounded)"
)

Progress = Callable[[int, int, int, float], None]  # step, horizon, pieces, seconds so far


@dataclass(frozen=True)
class StepStats:
    step: int
    pieces: int
    seconds: float


@dataclass
class _Run:
    """The reach analysis of one initial box."""

    status: str  # "safe" | "unsafe" | "open" | "timeout"
    proved: int  # steps 0..proved-1 hold for every state of the box (states and domain)
    trajectory: np.ndarray | None = None
    step: int | None = None
    reason: str | None = None
    split: int | None = None  # the input to split the box along, for "open"
    sets: list[list[Piece]] | None = None
    stats: list[StepStats] | None = None


def hull(pieces: list[Piece], origin: int, template: ReachTemplate) -> Piece:
    """One template polyhedron {x : D x ≤ h} containing every piece, h by rigorous LPs. D is
    the template's rows for the pieces' leaves (its first 2n rows ±eᵢ) plus the facet
    normals of the largest pieces' base boxes carried through their maps to the state
    space, so a piece that is an affine image of a box is contained tightly."""
    H = template.rows([p.leaf for p in pieces])
    n = H.shape[1]
    extra: list[np.ndarray] = []
    sized = sorted(pieces, key=lambda p: -float(np.prod(p.hi - p.lo)))
    for rank, p in enumerate(sized[:EXTRA_PIECES]):
        if np.linalg.cond(p.T) > 1e10:
            continue
        inv = np.linalg.inv(p.T)
        for v in inv:
            top = np.abs(v).max()
            if top > 0 and np.isfinite(top):
                extra += [v / top, -v / top]
        if rank == 0:  # the largest piece's rows, carried to the state: the template flows
            for v in p.G[:CARRIED_ROWS] @ inv:
                top = np.abs(v).max()
                if top > 0 and np.isfinite(top):
                    extra.append(v / top)
    D = _distinct(np.vstack([H, *([np.array(extra)] if extra else [])]), 2 * n)
    f = Affine(D, np.zeros(len(D)), np.zeros(len(D)))
    h = np.max(np.array(supports([(p, f) for p in pieces])), axis=0)
    hi, lo = h[:n], -h[n : 2 * n]
    return Piece(D[2 * n :], h[2 * n :], lo, hi, np.eye(n), np.zeros(n), np.zeros(n), origin)


def _distinct(D: np.ndarray, keep: int) -> np.ndarray:
    """D without rows nearly parallel (cos > 0.9999) to an earlier one; the first ``keep``
    rows always stay."""
    unit = D / np.linalg.norm(D, axis=1, keepdims=True)
    chosen: list[int] = list(range(keep))
    for i in range(keep, len(D)):
        if not chosen or (unit[chosen] @ unit[i]).max() < 0.9999:
            chosen.append(i)
    return D[chosen]


def unsafe_rows(plant: Plant, safe: Formula) -> list[Case]:
    """The complement of the safe set as cases of rows over the state."""
    return cases(state_policy(plant), nnf(safe, True))


def _case_affine(case: Case, n: int, mag: np.ndarray) -> Affine:
    """The rows of a case (Σ k x + c <= 0, strict ones relaxed) as float data with the
    rounding of their rational coefficients in ``err``."""
    A = np.zeros((len(case.rows), n))
    a0 = np.zeros(len(case.rows))
    err = np.zeros(len(case.rows))
    for r, row in enumerate(case.rows):
        for i, k in row.x:
            A[r, i] = float(k)
            err[r] += float(abs(k - Fraction(A[r, i]))) * 2 * mag[i]
        a0[r] = float(row.const)
        err[r] += float(abs(row.const - Fraction(a0[r]))) * 2 + 1e-300
    return Affine(A, a0, err)


def domain_bounds(policy: Policy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lo = np.array([-np.inf if i.low is None else i.low for i in policy.inputs])
    hi = np.array([np.inf if i.high is None else i.high for i in policy.inputs])
    return lo, hi, np.isfinite(lo) | np.isfinite(hi)


def polytopes(
    policy: Policy,
    plant: Plant,
    init: tuple[np.ndarray, np.ndarray],
    safe: Formula,
    horizon: int,
    *,
    deadline: Deadline,
    max_pieces: int | None = None,
    progress: Progress | None = None,
    keep_sets: bool = False,
) -> ClosedLoopResult:
    """Safety of ``safe`` for ``horizon`` steps from the box ``init`` (see the module);
    ``max_pieces`` None: ``MAX_PIECES`` up to ``lp.VERTEX_DIM`` states, ``MAX_PIECES_LP``
    beyond."""
    start = time.perf_counter()
    plant = plant.bind(policy)
    if max_pieces is None:
        max_pieces = MAX_PIECES if plant.n <= VERTEX_DIM else MAX_PIECES_LP
    loop = Loop(policy, plant)
    template = reach_template(policy, plant)
    bad = unsafe_rows(plant, safe)
    lo0, hi0 = (np.asarray(a, float) for a in init)
    queue: list[tuple[np.ndarray, np.ndarray, int, int]] = [(lo0, hi0, 0, 0)]
    proved = horizon
    first: _Run | None = None
    parts = 0
    reason = None
    while queue:
        lo, hi, depth, inherited = queue.pop()
        run = _reach(
            loop,
            template,
            bad,
            safe,
            (lo, hi),
            horizon,
            deadline,
            max_pieces,
            progress if depth == 0 else None,
            keep_sets and depth == 0,
        )
        first = first or run
        parts += 1
        if run.status == "unsafe":
            return ClosedLoopResult(
                "unsafe",
                METHOD,
                run.trajectory,
                run.step,
                run.reason,
                time.perf_counter() - start,
                stats=tuple(first.stats or ()),
                sets=first.sets,
            )
        if run.status == "safe":
            continue
        if run.status == "timeout" or depth >= MAX_DEPTH or deadline.passed():
            proved = min(proved, max(run.proved, inherited))
            if run.status == "timeout" and depth == 0:
                reason = run.reason
            elif run.status == "timeout" or deadline.passed():
                reason = (
                    f"timeout while refining: {parts} parts of the initial box checked, "
                    f"split up to {depth} times"
                )
            else:
                reason = (
                    f"{run.reason}; the initial box was split {depth} times without deciding it"
                )
            proved = min([proved, *(q[3] for q in queue)])
            queue.clear()
            break
        proved_here = max(run.proved, inherited)
        k = (
            run.split
            if run.split is not None
            else int(np.argmax((hi - lo) / np.maximum(hi0 - lo0, 1e-300)))
        )
        mid = (lo[k] + hi[k]) / 2
        left_hi, right_lo = hi.copy(), lo.copy()
        left_hi[k], right_lo[k] = mid, mid
        queue += [(right_lo, hi, depth + 1, proved_here), (lo, left_hi, depth + 1, proved_here)]
    seconds = time.perf_counter() - start
    assert first is not None
    stats, sets = tuple(first.stats or ()), first.sets
    if reason is None:
        note = None if parts == 1 else f"proved on {parts} parts of the initial box"
        return ClosedLoopResult("safe", METHOD, None, None, note, seconds, stats, sets)
    found = falsify(policy, plant, init, safe, horizon)
    if found is not None:
        return ClosedLoopResult(
            "unsafe",
            METHOD + "; counterexample by simulation",
            *found,
            time.perf_counter() - start,
            stats,
            sets,
        )
    return ClosedLoopResult(
        "unknown",
        METHOD,
        None,
        proved,
        f"{reason}; steps 0..{proved - 1} proved safe for every initial state"
        if proved > 0
        else reason,
        seconds,
        stats,
        sets,
    )


def _reach(
    loop: Loop,
    template: ReachTemplate,
    bad: list[Case],
    safe: Formula,
    box: tuple[np.ndarray, np.ndarray],
    horizon: int,
    deadline: Deadline,
    max_pieces: int,
    progress: Progress | None,
    keep_sets: bool,
) -> _Run:
    policy, plant = loop.policy, loop.plant
    n = plant.n
    d_lo, d_hi, bounded = domain_bounds(policy)
    pieces = [Piece.box(*box)]
    sets: list[list[Piece]] | None = [pieces] if keep_sets else None
    stats: list[StepStats] = []
    t0 = time.perf_counter()

    def candidate(piece: Piece, xi: np.ndarray | None, k: int, what: str) -> _Run:
        """Replay the candidate if it is an initial state; else ask for a split."""
        if xi is not None and piece.origin == 0:
            x0 = np.clip(xi, box[0], box[1])
            found = replay(policy, plant, safe, x0, horizon)
            if found is not None:
                return _Run("unsafe", k, found[0], found[1], found[2] + " (replayed in float64)")
        split = None
        if piece.origin == 0:
            influence = np.abs(piece.T).sum(axis=0) * (box[1] - box[0])
            split = int(np.argmax(influence))
        return _Run(
            "open",
            k,
            reason=f"the {what} at step {k} could not be proved",
            split=split,
            sets=sets,
            stats=stats,
        )

    violated = unsafe_witness(pieces, bad, n)
    if violated is not None:
        return candidate(pieces[violated[0]], violated[1], 0, "safe set")
    for k in range(horizon):
        if deadline.passed():
            return _Run(
                "timeout", k, reason=f"timeout at step {k} of {horizon}", sets=sets, stats=stats
            )
        ranges = obs_ranges(loop, pieces)
        for i, (zl, zh) in enumerate(ranges):
            outside = bounded & ((zl < d_lo) | (zh > d_hi))
            if outside.any():
                r = int(np.flatnonzero(outside)[0])
                sign = 1.0 if zh[r] > d_hi[r] else -1.0
                obs = loop.observation()
                f = Affine(sign * obs.A[r : r + 1], sign * obs.a0[r : r + 1], obs.err[r : r + 1])
                return candidate(pieces[i], witness(pieces[i], f), k, "observation's domain check")
        succ = step(loop, pieces, ranges)
        pieces = [s.piece for s in succ]
        violated = unsafe_witness(pieces, bad, n)
        if violated is not None:
            return candidate(pieces[violated[0]], violated[1], k + 1, "safe set")
        if len(pieces) > max_pieces:
            pieces = [hull(pieces, k + 1, template)]
        pieces = prune_rows(pieces, PRUNE_ROWS)
        pieces = [
            hull([p], k + 1, template) if p.G.shape[0] > MAX_ROWS and p.origin <= k else p
            for p in pieces
        ]
        if sets is not None:
            sets.append(pieces)
        stats.append(StepStats(k + 1, len(pieces), time.perf_counter() - t0))
        if progress is not None:
            progress(k + 1, horizon, len(pieces), time.perf_counter() - t0)
    return _Run("safe", horizon, sets=sets, stats=stats)


def unsafe_witness(
    pieces: list[Piece], bad: list[Case], n: int
) -> tuple[int, np.ndarray | None] | None:
    """None when every piece is proved inside the safe set; else a piece index and a
    candidate base point of it outside (the solver's)."""
    if not bad:
        return None
    tests = []
    for i, p in enumerate(pieces):
        mag = p.state_mag()
        for case in bad:
            f = _case_affine(case, n, mag)
            if (interval(p, f)[0] > 0).any():
                continue  # a row of the unsafe case holds nowhere on the piece
            tests.append((i, constrain(p, f, np.zeros(len(f.a0)))))
    alive = nonempty([t[1] for t in tests])
    for (i, piece), ok in zip(tests, alive, strict=True):
        if ok:
            return i, witness(piece)
    return None
