"""Sets of plant states as affine images of polytopes, and one closed-loop step of them.

A piece is the set {T ξ + t + b : G ξ ≤ g, lo ≤ ξ ≤ hi, |b| ≤ ρ}: a polytope Q in base
coordinates ξ (the initial state when ``origin`` is 0), an affine map to the state, and a
bloat box ρ that absorbs every rounding error. Affine maps are applied to (T, t) without
ever inverting anything, so a piece that stays in one leaf is mapped exactly; splitting by a
leaf cell or a clip piece only adds rows to Q.

One step of the closed loop x⁺ = A x + B y + c, y = the float64 controller at the double
nearest C x + d, is taken for each piece as the piecewise-affine map it is:

- the observation's range (LP supports) and its rounding to doubles (|z − round(z)| ≤
  2⁻⁵³|z| + 2⁻¹⁰⁷⁴) give the leaves it can reach (``verify.regions``); the part of the piece
  whose rounded observation can reach a leaf gets that leaf cell's rows (widened by the
  rounding), and an LP proves the parts that are empty;
- in a leaf, each output's float leaf value is U(x) + ζ with U affine and |ζ| within the
  observation's rounding through the leaf's coefficients plus the leaf sum's rounding bound
  (``rounding.rounding_bounds``); identity is that; clip is split into its three pieces where
  the range of U crosses a bound (``low`` and ``high`` are constants there); tanh_affine is
  enclosed on the range of its leaf value between two parallel lines (the secant slope, and
  the extremes of the difference found at the range's ends and at the two points where the
  derivative equals the slope), assuming the C library's tanh within 1e-12 of tanh, as
  ``bmc`` does; a wide range is first split into parts (rows on U), each with its own band;
- the next state is then an affine function of x plus a disturbance bounded per state.

Every floating-point product or sum of k ≤ 1000 terms is padded outward by PAD = 1e-12
times the sum of its terms' magnitudes, more than 8 times its worst rounding error
γ_k·Σ|terms| ≤ 1.2e-13·Σ|terms|; LP optima are rigorous upper bounds (``verify.lp``). So each
piece contains every state the real-arithmetic plant reaches under the float64 controller.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import overload

import numpy as np

from icct.ir import Policy, Split, Transform

from ..lp import LP, TIGHT, VERTEX_DIM, maximize, maximize_directions, slack_lp, vertices
from ..plants import Plant
from ..regions import regions
from ..rounding import deployed, rounding_bounds

PAD = 1e-12  # relative outward padding of every float computation (see the docstring)
TINY = 1e-300  # absolute padding: underflow, far below any state that matters
_U = 2.0**-53
_ETA = 2.0**-1074
_TANH_ERR = 1e-12  # assumed bound on |math.tanh - tanh| (as bmc), relative to the span
TANH_WIDTH = 0.25  # a tanh_affine leaf value range wider than this is split...
TANH_PARTS = 6  # ... into at most this many parts


@overload
def pad(magnitude: float) -> float: ...
@overload
def pad(magnitude: np.ndarray) -> np.ndarray: ...
def pad(magnitude: np.ndarray | float) -> np.ndarray | float:
    """The outward allowance for a float computation whose terms have this magnitude."""
    return PAD * magnitude + TINY


@dataclass(frozen=True)
class Piece:
    """{T ξ + t + b : G ξ ≤ g, lo ≤ ξ ≤ hi, |b| ≤ rho}; ``leaf`` is the leaf its last step
    used (None before the first), ``origin`` the step at which ξ was the state."""

    G: np.ndarray  # (k, n)
    g: np.ndarray  # (k,)
    lo: np.ndarray  # (n,)
    hi: np.ndarray  # (n,)
    T: np.ndarray  # (n, n)
    t: np.ndarray  # (n,)
    rho: np.ndarray  # (n,)
    origin: int
    leaf: int | None = None

    @staticmethod
    def box(lo: np.ndarray, hi: np.ndarray, origin: int = 0) -> Piece:
        n = len(lo)
        return Piece(
            np.zeros((0, n)),
            np.zeros(0),
            np.asarray(lo, float).copy(),
            np.asarray(hi, float).copy(),
            np.eye(n),
            np.zeros(n),
            np.zeros(n),
            origin,
        )

    @property
    def xi_mag(self) -> np.ndarray:
        return np.maximum(np.abs(self.lo), np.abs(self.hi))

    def with_rows(self, G: np.ndarray, g: np.ndarray) -> Piece:
        return replace(self, G=np.vstack([self.G, G]), g=np.concatenate([self.g, g]))

    def state_mag(self) -> np.ndarray:
        """An interval bound on |x| over the piece (cheap, loose)."""
        return np.abs(self.T) @ self.xi_mag + np.abs(self.t) + self.rho


@dataclass(frozen=True)
class Affine:
    """f(x) = A x + a0, rows of affine functions of the state (float data, exact)."""

    A: np.ndarray  # (q, n)
    a0: np.ndarray  # (q,)
    err: np.ndarray  # (q,) |f_exact − f| ≤ err on the piece it was built for (0: exact)


def in_base(piece: Piece, f: Affine) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """f over the piece as c ξ + k with |f(x) − (c ξ + k)| ≤ slack for every x of the piece
    (the bloat, the rounding of c and k, and f's own error)."""
    c = f.A @ piece.T
    k = f.A @ piece.t + f.a0
    absA = np.abs(f.A)
    slack = (
        absA @ piece.rho
        + pad(absA @ np.abs(piece.T)) @ piece.xi_mag
        + pad(absA @ np.abs(piece.t) + np.abs(f.a0))
        + f.err
    )
    return c, k, slack * (1 + 4 * PAD) + TINY


def interval(piece: Piece, f: Affine) -> tuple[np.ndarray, np.ndarray]:
    """A rigorous but loose [min, max] of f over the piece from its base box alone (no LP)."""
    c, k, slack = in_base(piece, f)
    a, b = c * piece.lo, c * piece.hi
    low = np.minimum(a, b).sum(axis=1)
    high = np.maximum(a, b).sum(axis=1)
    size = np.maximum(np.abs(a), np.abs(b)).sum(axis=1) + np.abs(k) + slack
    return low + k - slack - pad(size), high + k + slack + pad(size)


def support_lps(piece: Piece, f: Affine) -> tuple[list[LP], np.ndarray]:
    """LPs whose optima plus the returned offsets bound max f over the piece, row by row."""
    c, k, slack = in_base(piece, f)
    lps = [LP(row, piece.G, piece.g, piece.lo, piece.hi) for row in c]
    return lps, k + slack


def supports(items: Sequence[tuple[Piece, Affine]]) -> list[np.ndarray]:
    """Rigorous upper bounds of max f over each piece: LPs of all items in one HiGHS call,
    or by the piece's vertices when one piece is asked many directions
    (``lp.maximize_directions``)."""
    lps: list[LP] = []
    offsets = []
    many: list[tuple[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]] = []
    for i, (piece, f) in enumerate(items):
        if len(f.a0) >= 8:
            c, k, slack = in_base(piece, f)
            many.append((i, (piece.G, piece.g, piece.lo, piece.hi), c))
            offsets.append(k + slack)
            continue
        got, off = support_lps(piece, f)
        lps += got
        offsets.append(off)
    found = dict(
        zip(
            [i for i, _, _ in many],
            maximize_directions([(poly, c) for _, poly, c in many]),
            strict=True,
        )
    )
    sols = iter(maximize(lps))
    out = []
    for i, off in enumerate(offsets):
        b = found[i] if i in found else np.array([next(sols).bound for _ in off])
        total = b + off
        out.append(total + pad(np.abs(b) + np.abs(off)))
    return out


def constrain(piece: Piece, f: Affine, upper: np.ndarray) -> Piece:
    """The piece with rows f(x) ≤ upper added, relaxed by the rounding (a superset of the
    exact part of the piece where f ≤ upper)."""
    c, k, slack = in_base(piece, f)
    rhs = upper - k + slack
    return piece.with_rows(c, rhs + pad(np.abs(upper) + np.abs(k) + slack))


def nonempty(pieces: Sequence[Piece], known: Sequence[int] | None = None) -> list[bool]:
    """False where an LP proves the piece empty (one HiGHS call for all); pieces with at
    most ``known[i]`` rows are taken as non-empty without an LP (their rows were tested)."""
    todo, keys = [], []
    out = [True] * len(pieces)
    for i, p in enumerate(pieces):
        if not p.G.shape[0] or (known is not None and p.G.shape[0] <= known[i]):
            continue
        s = slack_lp(p.G, p.g, p.lo, p.hi)
        if s is None:
            continue
        todo.append(s.lp)
        keys.append(i)
    for i, sol in zip(keys, maximize(todo), strict=True):
        out[i] = not sol.bound < 0
    return out


def prune_rows(pieces: Sequence[Piece], above: int) -> list[Piece]:
    """The pieces with more than ``above`` rows without the rows tight at none of their
    vertices (``lp.vertices``; redundant ones, left by leaf cells and clip and tanh parts
    that later steps no longer touch). Dropping a row can only enlarge a piece, so a
    wrong vertex list costs precision, never soundness; a piece whose vertices are not
    found keeps every row, and so does every piece of more than ``lp.VERTEX_DIM`` states."""
    todo = [
        i
        for i, p in enumerate(pieces)
        if p.G.shape[0] > above and p.G.shape[1] <= VERTEX_DIM  # Qhull's cost explodes above
    ]
    out = list(pieces)
    found = vertices([(pieces[i].G, pieces[i].g, pieces[i].lo, pieces[i].hi) for i in todo])
    for i, V in zip(todo, found, strict=True):
        if V is None:
            continue
        p = pieces[i]
        slack = p.g[:, None] - p.G @ V.T
        keep = (slack <= TIGHT * (1.0 + np.abs(p.g))[:, None]).any(axis=1)
        out[i] = replace(p, G=p.G[keep], g=p.g[keep])
    return out


def witness(piece: Piece, f: Affine | None = None) -> np.ndarray | None:
    """A point ξ of the piece maximizing f (or any point), from the solver (a hint)."""
    if f is None:
        s = slack_lp(piece.G, piece.g, piece.lo, piece.hi) if piece.G.shape[0] else None
        if s is None:
            return (piece.lo + piece.hi) / 2
        (sol,) = maximize([s.lp])
        return None if sol.x is None else np.clip(sol.x[: len(piece.lo)], piece.lo, piece.hi)
    lps, _ = support_lps(piece, f)
    (sol,) = maximize(lps[:1])
    return None if sol.x is None else np.clip(sol.x, piece.lo, piece.hi)


# ------------------------------------------------------------------ the closed-loop step


@dataclass(frozen=True)
class Loop:
    """The closed loop's fixed data: plant bound to the policy, leaf laws as arrays."""

    policy: Policy
    plant: Plant
    _cuts: list[np.ndarray] = field(init=False, repr=False, compare=False)  # per input

    def __post_init__(self) -> None:
        cuts: list[list[float]] = [[] for _ in self.policy.inputs]
        for node in self.policy.nodes:
            if isinstance(node, Split):
                cuts[node.feature].append(float(node.threshold))
        for i, inp in enumerate(self.policy.inputs):
            cuts[i] += [v for v in (inp.low, inp.high) if v is not None]
        object.__setattr__(self, "_cuts", [np.array(sorted(c)) for c in cuts])

    @property
    def n(self) -> int:
        return self.plant.n

    def crosses(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Per observation: whether [lo, hi] (widened by rounding) meets a split threshold
        or a domain bound of that input, where the exact range matters."""
        fl, fh, _ = rounded(lo, hi)
        return np.array(
            [bool(((c >= fl[i]) & (c <= fh[i])).any()) for i, c in enumerate(self._cuts)]
        )

    def observation(self) -> Affine:
        C, d = self.plant.C, self.plant.d
        return Affine(C, d, np.zeros(len(d)))


@dataclass(frozen=True)
class Successor:
    """A next-step piece, and the leaf and clip pieces that produced it."""

    piece: Piece
    leaf: int


def obs_ranges(loop: Loop, pieces: Sequence[Piece]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Rigorous [min, max] of the real observation C x + d over each piece: the interval
    bound where it meets no split threshold of that input and stays in the domain (all that
    is needed of it then), LP supports elsewhere."""
    obs = loop.observation()
    out = [interval(p, obs) for p in pieces]
    items = []
    for i, (lo, hi) in enumerate(out):
        rows = np.flatnonzero(loop.crosses(lo, hi))
        if len(rows):
            f = Affine(obs.A[rows], obs.a0[rows], obs.err[rows])
            items += [(i, rows, f), (i, rows, Affine(-f.A, -f.a0, f.err))]
    sups = supports([(pieces[i], f) for i, _, f in items])
    for k in range(0, len(items), 2):
        i, rows, _ = items[k]
        lo, hi = out[i]
        lo[rows] = np.maximum(lo[rows], -sups[k + 1])
        hi[rows] = np.minimum(hi[rows], sups[k])
    return out


def rounded(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The box holding the double nearest every real of [lo, hi], and the rounding bound δ."""
    delta = _U * np.maximum(np.abs(lo), np.abs(hi)) + _ETA
    return lo - delta, hi + delta, delta


def step(
    loop: Loop, pieces: Sequence[Piece], ranges: Sequence[tuple[np.ndarray, np.ndarray]]
) -> list[Successor]:
    """Every piece's successors under the closed loop (its observations assumed in the
    policy's domain; the caller checks that first)."""
    policy, plant = loop.policy, loop.plant
    cells: list[tuple[Piece, int, dict[str, np.ndarray], int]] = []
    for piece, (zl, zh) in zip(pieces, ranges, strict=True):
        fl, fh, delta = rounded(zl, zh)
        reg = regions(
            policy,
            {
                inp.name: (float(a), float(b))
                for inp, a, b in zip(policy.inputs, fl, fh, strict=True)
            },
        )
        for r in range(len(reg)):
            lo_l, hi_l = reg.lo[r], reg.hi[r]
            sub = piece
            tight_hi = hi_l < fh
            tight_lo = lo_l > fl
            if tight_hi.any() or tight_lo.any():
                obs = loop.observation()
                rows = np.flatnonzero(tight_hi)
                if len(rows):
                    sub = constrain(
                        sub,
                        Affine(obs.A[rows], obs.a0[rows], obs.err[rows]),
                        hi_l[rows] + delta[rows],
                    )
                rows = np.flatnonzero(tight_lo)
                if len(rows):
                    sub = constrain(
                        sub,
                        Affine(-obs.A[rows], -obs.a0[rows], obs.err[rows]),
                        -(lo_l[rows] - delta[rows]),
                    )
            zlo, zhi = np.maximum(lo_l, fl), np.minimum(hi_l, fh)
            mag = np.maximum(np.abs(zlo), np.abs(zhi))
            n_terms = np.array([len(reg.terms[r][j]) for j in range(len(policy.outputs))])
            eps = rounding_bounds(
                reg.bias[r], reg.coef[r], n_terms, np.tile(mag, (len(policy.outputs), 1))
            )
            cells.append(
                (
                    sub,
                    int(reg.leaf[r]),
                    {"K": reg.coef[r], "b": reg.bias[r], "delta": delta, "eps": eps},
                    piece.G.shape[0],
                )
            )
    alive = nonempty([c[0] for c in cells], [c[3] for c in cells])
    # leaf values U(x) = K (C x + d) + b, with |u_float − U(x)| ≤ |K| δ + ε
    laws = []
    for (sub, leaf, law, _), ok in zip(cells, alive, strict=True):
        if not ok:
            continue
        K, b = law["K"], law["b"]
        A = K @ plant.C
        a0 = K @ plant.d + b
        err = pad(np.abs(K) @ np.abs(plant.C)) @ sub.state_mag() + pad(
            np.abs(K) @ np.abs(plant.d) + np.abs(b)
        )
        noise = np.abs(K) @ law["delta"] + law["eps"]
        laws.append((sub, leaf, Affine(A, a0, err), noise))
    nonlinear = [j for j, o in enumerate(policy.outputs) if o.transform.kind != "identity"]
    ranges_u: list[tuple[np.ndarray, np.ndarray] | None] = [None] * len(laws)
    if nonlinear:
        items = []
        for sub, _, U, _ in laws:
            sel = Affine(U.A[nonlinear], U.a0[nonlinear], U.err[nonlinear])
            items += [(sub, sel), (sub, Affine(-sel.A, -sel.a0, sel.err))]
        sups = supports(items)
        for i, (_, _, _, noise) in enumerate(laws):
            hi_u = np.full(len(policy.outputs), np.nan)
            lo_u = np.full(len(policy.outputs), np.nan)
            hi_u[nonlinear] = sups[2 * i] + noise[nonlinear]
            lo_u[nonlinear] = -sups[2 * i + 1] - noise[nonlinear]
            ranges_u[i] = (lo_u, hi_u)
    out: list[Successor] = []
    known = []
    for (sub, leaf, U, noise), u_range in zip(laws, ranges_u, strict=True):
        for part, gain, const, dist in _transform_pieces(policy, sub, U, noise, u_range):
            out.append(Successor(_advance(loop, part, gain, const, dist, leaf), leaf))
            known.append(sub.G.shape[0])
    keep = nonempty([s.piece for s in out], known)
    return [s for s, ok in zip(out, keep, strict=True) if ok]


def _transform_pieces(
    policy: Policy,
    sub: Piece,
    U: Affine,
    noise: np.ndarray,
    u_range: tuple[np.ndarray, np.ndarray] | None,
) -> list[tuple[Piece, np.ndarray, np.ndarray, np.ndarray]]:
    """The parts of a leaf's sub-piece on which every output is affine in x: (part, S, s,
    dist) with y ∈ S x + s ± dist there."""
    m, n = U.A.shape
    parts = [(sub, np.zeros((m, n)), np.zeros(m), np.zeros(m))]
    for j, out in enumerate(policy.outputs):
        t = out.transform
        new = []
        for part, S, s, dist in parts:
            for piece, row, c, e in _one_output(t, part, U, j, noise[j], u_range):
                S2, s2, d2 = S.copy(), s.copy(), dist.copy()
                S2[j], s2[j], d2[j] = row, c, e
                new.append((piece, S2, s2, d2))
        parts = new
    return parts


def _one_output(
    t: Transform,
    part: Piece,
    U: Affine,
    j: int,
    noise: float,
    u_range: tuple[np.ndarray, np.ndarray] | None,
) -> list[tuple[Piece, np.ndarray, float, float]]:
    """Output j on a part: [(part, gain row, constant, disturbance bound)]."""
    row, c, err = U.A[j], float(U.a0[j]), float(U.err[j])
    linear = (part, row, c, noise + err)
    if t.kind == "identity":
        return [linear]
    assert u_range is not None
    a, b = float(u_range[0][j]), float(u_range[1][j])
    low, high = t.ends()
    if t.kind == "clip":
        if b < low:
            return [(part, np.zeros_like(row), low, 0.0)]
        if a > high:
            return [(part, np.zeros_like(row), high, 0.0)]
        Uj = Affine(U.A[j : j + 1], U.a0[j : j + 1], U.err[j : j + 1])
        neg = Affine(-Uj.A, -Uj.a0, Uj.err)
        out = []
        mid = part
        if a < low:  # u < low possible: y = low where U(x) < low + noise
            out.append((constrain(part, Uj, np.array([low + noise])), np.zeros_like(row), low, 0.0))
            mid = constrain(mid, neg, np.array([-(low - noise)]))
        if b > high:
            out.append(
                (constrain(part, neg, np.array([-(high - noise)])), np.zeros_like(row), high, 0.0)
            )
            mid = constrain(mid, Uj, np.array([high + noise]))
        out.append((mid, row, c, noise + err))
        return out
    cuts = _segments(a, b)
    Uj = Affine(U.A[j : j + 1], U.a0[j : j + 1], U.err[j : j + 1])
    neg = Affine(-Uj.A, -Uj.a0, Uj.err)
    out = []
    for k, (s0, s1) in enumerate(itertools.pairwise(cuts)):
        seg = part
        if k > 0:  # u_float >= s0 here: U(x) >= s0 - noise
            seg = constrain(seg, neg, np.array([-(s0 - noise)]))
        if k < len(cuts) - 2:
            seg = constrain(seg, Uj, np.array([s1 + noise]))
        wide = 2 * (noise + err) + pad(abs(s0) + abs(s1))  # u_float on the segment's part
        slope, offset, half = tanh_band(
            t, s0 - wide if k > 0 else a, s1 + wide if k < len(cuts) - 2 else b
        )
        out.append(
            (
                seg,
                slope * row,
                slope * c + offset,
                abs(slope) * (noise + err)
                + half
                + pad(abs(slope) * (abs(c) + np.abs(row).sum()) + abs(offset)),
            )
        )
    return out


def _segments(a: float, b: float) -> list[float]:
    """Cut points splitting [a, b] into at most TANH_PARTS equal parts no wider than
    TANH_WIDTH (the narrower a part, the tighter tanh's enclosure on it)."""
    k = min(TANH_PARTS, max(1, math.ceil((b - a) / TANH_WIDTH))) if b > a else 1
    return [a + (b - a) * i / k for i in range(k)] + [b]


def tanh_band(t: Transform, a: float, b: float) -> tuple[float, float, float]:
    """Slope α, offset β and half-width w with |deployed(u) − (α u + β)| ≤ w on [a, b]."""
    low, high = t.ends()
    h = 0.5 * (high - low)
    ga, gb = deployed(t, a), deployed(t, b)
    alpha = (gb - ga) / (b - a) if b > a else h * (1 - math.tanh(a) ** 2)
    points = [a, b]
    if 0 < alpha < h:
        s = math.sqrt(1 - alpha / h)
        if s < 1:
            u_star = math.atanh(s)
            points += [u for u in (u_star, -u_star) if a < u < b]
    diffs = [deployed(t, u) - alpha * u for u in points]
    lo_d, hi_d = min(diffs), max(diffs)
    span = abs(low) + abs(high) + h
    err = _TANH_ERR * span + pad(span + abs(alpha) * max(abs(a), abs(b)))
    return alpha, (lo_d + hi_d) / 2, (hi_d - lo_d) / 2 + err


def _advance(
    loop: Loop, part: Piece, S: np.ndarray, s: np.ndarray, dist: np.ndarray, leaf: int
) -> Piece:
    """The image of a part under x⁺ = A x + B y + c with y ∈ S x + s ± dist."""
    A, B, c = loop.plant.A, loop.plant.B, loop.plant.c
    absB = np.abs(B)
    M = A + B @ S
    e = B @ s + c
    err_M = pad(np.abs(A) + absB @ np.abs(S))
    err_e = pad(absB @ np.abs(s) + np.abs(c))
    T2 = M @ part.T
    t2 = M @ part.t + e
    absM = np.abs(M)
    rho = (
        absM @ part.rho
        + err_M @ part.state_mag()
        + err_e
        + absB @ dist
        + pad(absM @ np.abs(part.T)) @ part.xi_mag
        + pad(absM @ np.abs(part.t) + np.abs(e))
    )
    return replace(part, T=T2, t=t2, rho=rho * (1 + 8 * PAD) + TINY, leaf=leaf)
