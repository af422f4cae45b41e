"""Deciding linear properties exactly, leaf by leaf, with LPs (``method="lp"``).

A property is violated iff some double input x of the region satisfies ``assume`` and not
``guarantee``. That formula (negation normal form) is split into a disjunction of
conjunctions, and each conjunction is decided on every reachable leaf separately: in a leaf
the inputs are the doubles of a box, each output's float leaf value is
u_j = b_j + Σ c_ji·x_i + w_j with |w_j| ≤ ε_j (``rounding.rounding_bounds``), and the deployed
output is affine in u on each of its pieces — identity: u; clip: ``low`` where u < low,
``high`` where u > high, u in between (the three pieces are three cases); a tanh_affine
output compared alone with a constant is the exactly equivalent comparison of u with a
double (``rounding.leaf_value_condition``). So every case is a polytope over (x, w) in a box,
and the question is whether it is empty.

Each row's coefficients are computed in float64 and the row is relaxed by a rigorous bound
on that rounding, so the polytope solved contains the exact one. It is decided in stages:
1. leaf-box pruning: a row that no point of the box satisfies (interval bound) empties the
   case; a case whose rows hold on the whole box has every input of the leaf as a candidate;
2. one slack LP per remaining case (all cases in one HiGHS call, ``verify.lp``): the largest
   common slack s of the rows. A rigorous dual bound s < 0 proves the case empty;
3. otherwise the LP's point is a candidate, and if it does not replay, a second LP with the
   rounding margins taken against the violation gives a more robust one.
Every candidate is replayed on the reference evaluator (``verdicts.replay_violation``):
"violated" is always a real double input. A case that can be neither emptied nor replayed
lies within float rounding of a boundary (a knife edge). Two exact tests remain: if its only
output row is a bound on one output and its input rows hold on the whole leaf box, the
sign-picked vertex decides it as ``verify.ranges`` does (the float leaf value is monotone in
each input); otherwise z3 decides the one conjunction in exact rational arithmetic (leaf
values within their rounding bounds, strict rows strict), which settles cases such as a
strict row on a degenerate box. What is still open is "unknown" with that reason, never a
guess.

Vacuity: a proof is marked vacuous when the assumption alone is provably empty in the region.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from fractions import Fraction
from typing import Literal

import numpy as np
import z3

from icct.ir import Box, Interval, Policy, evaluate_in_leaves
from icct.ir.floats import DBL_MAX, float_down, float_up

from .expressions import ActionIs, And, Compare, Const, Formula, Or, holds, nnf
from .lp import ETA, U, gamma, maximize, slack_lp
from .properties import Property
from .regions import Regions, regions
from .rounding import leaf_value_condition, rounding_bounds
from .smt import Unsupported, real
from .verdicts import replay_violation

METHOD = "LP per leaf (HiGHS, rigorous dual bounds, witnesses replayed)"
MAX_CASES = 4096  # conjunctions × clip pieces per leaf before the formula is refused
_BIG_INPUT = 1e15  # leaf boxes beyond this have no useful LP bound (callers fall back)


@dataclass(frozen=True)
class Row:
    """Σ x-coefficients·x + Σ u-coefficients·u + Σ p-coefficients·p + const, < 0 (strict) or
    <= 0: u_j the float leaf value of output j, p_k action k's probability in the leaf."""

    x: tuple[tuple[int, Fraction], ...]
    u: tuple[tuple[int, Fraction], ...]
    p: tuple[tuple[int, Fraction], ...]
    const: Fraction
    strict: bool


@dataclass(frozen=True)
class Case:
    """A conjunction of rows (and, for discrete policies, action conditions)."""

    rows: tuple[Row, ...]
    actions: tuple[ActionIs, ...] = ()


def _dnf(f: Formula) -> Iterator[list[Formula]]:
    """The conjunctions of atoms whose disjunction is ``f`` (negation normal form)."""
    if isinstance(f, Or):
        for a in f.args:
            yield from _dnf(a)
    elif isinstance(f, And):
        parts = [list(_dnf(a)) for a in f.args]
        total = math.prod(len(p) for p in parts)
        if total > MAX_CASES:
            raise Unsupported(f"the formula has {total} cases (more than {MAX_CASES})")
        for combo in itertools.product(*parts):
            yield [atom for conj in combo for atom in conj]
    else:
        yield [f]


def cases(policy: Policy, f: Formula) -> list[Case]:
    """``f`` (NNF, over x, y, p and the action) as cases over x, u and p: each output
    replaced by its transform's pieces. Unsupported for a tanh_affine output inside a
    larger expression."""
    out: list[Case] = []
    for conj in _dnf(f):
        if any(isinstance(a, Const) and not a.value for a in conj):
            continue
        atoms = [a for a in conj if not isinstance(a, Const)]
        compares = [a for a in atoms if isinstance(a, Compare)]
        actions = tuple(a for a in atoms if isinstance(a, ActionIs))
        clip = sorted(
            {
                v[1]
                for a in compares
                for v, _ in a.lin.terms
                if v[0] == "y" and policy.outputs[v[1]].transform.kind == "clip"
            }
        )
        for pieces in itertools.product(("low", "mid", "high"), repeat=len(clip)):
            rows: list[Row] = []
            alive = True
            for j, piece in zip(clip, pieces, strict=True):
                rows += _piece_rows(policy, j, piece)
            for a in compares:
                got = _rows(policy, a, dict(zip(clip, pieces, strict=True)))
                if got is None:
                    alive = False
                    break
                rows += got
            if alive:
                out.append(Case(tuple(rows), actions))
            if len(out) > MAX_CASES:
                raise Unsupported(f"the formula has more than {MAX_CASES} cases")
    return out


def _piece_rows(policy: Policy, j: int, piece: str) -> list[Row]:
    t = policy.outputs[j].transform
    low, high = map(Fraction, t.ends())
    one = ((j, Fraction(1)),)
    neg = ((j, Fraction(-1)),)
    if piece == "low":  # u < low
        return [Row((), one, (), -low, True)]
    if piece == "high":  # u > high
        return [Row((), neg, (), high, True)]
    return [Row((), neg, (), low, False), Row((), one, (), -high, False)]  # low <= u <= high


def _rows(policy: Policy, a: Compare, pieces: dict[int, str]) -> list[Row] | None:
    """One comparison as rows (two for ==), or None when it is false on this piece."""
    xs: dict[int, Fraction] = {}
    us: dict[int, Fraction] = {}
    ps: dict[int, Fraction] = {}
    const = a.lin.const
    ys = [(v[1], k) for v, k in a.lin.terms if v[0] == "y"]
    tanh = [j for j, _ in ys if policy.outputs[j].transform.kind == "tanh_affine"]
    if tanh:
        if len(a.lin.terms) != 1:
            name = policy.outputs[tanh[0]].name
            raise Unsupported(
                f"tanh_affine output {name!r} inside a linear expression: state "
                f"its bounds alone (e.g. {name} <= 1.5)"
            )
        return _tanh_rows(policy, a)
    for (kind, i), k in a.lin.terms:
        if kind == "x":
            xs[i] = xs.get(i, Fraction(0)) + k
        elif kind == "p":
            ps[i] = ps.get(i, Fraction(0)) + k
        else:
            t = policy.outputs[i].transform
            piece = pieces.get(i, "mid")
            if t.kind == "clip" and piece != "mid":
                const += k * Fraction(t.ends()[0 if piece == "low" else 1])
            else:
                us[i] = us.get(i, Fraction(0)) + k
    row = Row(
        tuple(sorted(xs.items())),
        tuple(sorted(us.items())),
        tuple(sorted(ps.items())),
        const,
        a.op == "<",
    )
    if a.op != "==":
        return [row]
    neg = Row(
        tuple((i, -k) for i, k in row.x),
        tuple((i, -k) for i, k in row.u),
        tuple((i, -k) for i, k in row.p),
        -const,
        False,
    )
    return [row, neg]


def _tanh_rows(policy: Policy, a: Compare) -> list[Row] | None:
    (((_, j), k),) = a.lin.terms
    v = -a.lin.const / k
    op = a.op if k > 0 else {"<=": ">=", "<": ">", "==": "=="}[a.op]
    t = policy.outputs[j].transform
    rows: list[Row] = []
    for o in ("<=", ">=") if op == "==" else (op,):
        cond = leaf_value_condition(t, o, v)
        if cond is False:
            return None
        if cond is True:
            continue
        rel, edge = cond
        e = Fraction(edge)
        if rel in ("<", "<="):
            rows.append(Row((), ((j, Fraction(1)),), (), -e, rel == "<"))
        else:
            rows.append(Row((), ((j, Fraction(-1)),), (), e, rel == ">"))
    return rows


# ------------------------------------------------------------------ rows on one region


@dataclass(frozen=True)
class _Block:
    """One case on every leaf of a region: rows as arrays over z = (x, w), relaxed."""

    G: np.ndarray  # (L, R, n + k) float coefficients (x, then one w per output in ``outs``)
    h: np.ndarray  # (L, R): exact row ⊆ {G z <= h}; h includes the rounding relaxation
    h_tight: np.ndarray  # (L, R): G z <= h_tight (with |w| at its worst) ⟹ exact row, strictly
    alive: np.ndarray  # (L,) the action conditions and constant rows allow the case
    outs: tuple[int, ...]  # outputs whose leaf value appears


def _float(q: Fraction) -> tuple[float, float]:
    """The nearest double and an upper bound on the distance to it."""
    f = float(q)
    return f, float(abs(q - Fraction(f))) * (1 + 2**-50) + ETA


def _block(reg: Regions, case: Case, eps: np.ndarray) -> _Block:
    L, n = reg.lo.shape
    outs = tuple(sorted({j for r in case.rows for j, _ in r.u}))
    widx = {j: n + i for i, j in enumerate(outs)}
    R = len(case.rows)
    G = np.zeros((L, R, n + len(outs)))
    h = np.zeros((L, R))
    tight = np.zeros((L, R))
    mag = np.maximum(np.abs(reg.lo), np.abs(reg.hi))  # (L, n)
    alive = np.ones(L, dtype=bool)
    for a in case.actions:
        probs = reg.bias  # discrete: leaf probabilities; deployed action: argmax, lowest index
        taken = np.argmax(probs, axis=1)
        alive &= (taken == a.action) == a.positive
    with np.errstate(all="ignore"):
        for r, row in enumerate(case.rows):
            gx = np.zeros((L, n))
            err_g = np.zeros((L, n))
            size_g = np.zeros((L, n))
            c0, dc0 = _float(row.const)
            const = np.full(L, c0)
            err_c = np.full(L, dc0)
            size_c = np.full(L, abs(c0))
            for i, k in row.x:
                kf, dk = _float(k)
                gx[:, i] += kf
                err_g[:, i] += dk
                size_g[:, i] += abs(kf)
            for j, k in row.u:
                kf, dk = _float(k)
                cj, bj = reg.coef[:, j, :], reg.bias[:, j]
                gx += kf * cj
                err_g += dk * np.abs(cj)
                size_g += abs(kf) * np.abs(cj)
                const += kf * bj
                err_c += dk * np.abs(bj) + dk * eps[:, j]
                size_c += abs(kf) * np.abs(bj)
                G[:, r, widx[j]] = kf
            for j, k in row.p:
                kf, dk = _float(k)
                const += kf * reg.bias[:, j]
                err_c += dk * np.abs(reg.bias[:, j])
                size_c += abs(kf) * np.abs(reg.bias[:, j])
            terms = len(row.x) + len(row.u) + len(row.p) + 1
            g = 2 * gamma(terms + 1)
            err = ((err_g + g * size_g) * mag).sum(axis=1) + err_c + g * size_c
            err = err * (1 + 2 * gamma(n + 4)) + (n + 4) * ETA
            G[:, r, :n] = gx
            h[:, r] = -const + err
            # the exact row holds strictly wherever this tighter float row holds: rounding
            # of the row, |w| at its worst, and rounding x to a double all taken against it
            w_worst = sum(abs(float(k)) * eps[:, j] for j, k in row.u)
            x_round = (np.abs(gx) * (U * mag + ETA)).sum(axis=1)
            tight[:, r] = -const - 2 * (err + w_worst + x_round) - 4 * ETA
    return _Block(G, h, tight, alive, outs)


# ------------------------------------------------------------------ deciding

Confirm = Callable[[tuple[float, ...]], bool]


@dataclass(frozen=True)
class _Scope:
    """One case on the region it allows: its single-input rows folded into the region's box
    (rounded to doubles exactly, as the box method does: ``x <= 0.1`` is
    ``x <= float_down(0.1)``), its other rows kept, with the leaves of that box."""

    policy: Policy
    case: Case
    reg: Regions
    eps: np.ndarray  # (L, m) rounding bound of each leaf value, on each leaf's box
    block: _Block


@dataclass
class _Work:
    """One case on one leaf, still to decide."""

    scope: _Scope
    r: int  # leaf row in the scope's regions
    ci: int  # case index
    G: np.ndarray  # its non-zero rows
    h: np.ndarray
    lo: np.ndarray  # box of z = (x, w)
    hi: np.ndarray
    point: np.ndarray | None = None  # a candidate input, when one is known

    def clip(self, x: np.ndarray) -> tuple[float, ...]:
        reg = self.scope.reg
        return tuple(
            float(v) for v in np.clip(x[: reg.lo.shape[1]], reg.lo[self.r], reg.hi[self.r])
        )


@dataclass(frozen=True)
class Outcome:
    """A replayed counterexample, or none with the leaves where a case stayed open (knife
    edges within float rounding of a boundary; none: the property holds)."""

    witness: tuple[float, ...] | None
    open_leaves: tuple[int, ...] = ()


def find_violation(
    policy: Policy,
    region: Box,
    prop: Property,
    formula: Formula | None = None,
    confirm: Confirm | None = None,
) -> Outcome:
    """Search ``region`` for a double input with ``assume`` and not ``guarantee``, each
    candidate replayed against ``prop`` (or: for one satisfying ``formula``, an NNF formula
    over the same variables, each candidate checked by ``confirm``). Unsupported when the
    property is not polyhedral or the region too wide for LP bounds."""
    f = formula if formula is not None else And((nnf(prop.assume), nnf(prop.guarantee, True)))
    if confirm is None:

        def confirm(point: tuple[float, ...]) -> bool:
            return replay_violation(policy, region, prop, point) is not None

    work: list[_Work] = []
    for ci, case in enumerate(cases(policy, f)):
        scope = _scope(policy, region, case)
        if scope is not None:
            work += _prepare(scope, ci)

    def replayed(items: list[tuple[_Work, np.ndarray]]) -> tuple[float, ...] | None:
        for w, x in sorted(items, key=lambda item: (item[0].ci, item[0].r)):
            point = w.clip(x)
            if confirm(point):
                return point
        return None

    found = replayed([(w, w.point) for w in work if w.point is not None])
    if found is not None:
        return Outcome(found)
    todo = [w for w in work if len(w.G)]
    slacks = [slack_lp(w.G, w.h, w.lo, w.hi) for w in todo]
    if any(s is None for s in slacks):
        raise Unsupported("a leaf box is too wide for a useful LP bound")
    sols = maximize([s.lp for s in slacks if s is not None])
    found = replayed(
        [
            (w, sol.x)
            for w, sol in zip(todo, sols, strict=True)
            if sol.x is not None and not sol.bound < 0
        ]
    )
    if found is not None:
        return Outcome(found)
    open_work = [w for w in work if not len(w.G)] + [
        w for w, sol in zip(todo, sols, strict=True) if not sol.bound < 0
    ]
    found = _robust(open_work, replayed)
    if found is not None:
        return Outcome(found)
    still = []
    for w in open_work:
        decided = _vertex_decides(w, confirm)
        if decided is None:
            decided = _exactly(w, confirm)
        if decided is None:
            still.append(int(w.scope.reg.leaf[w.r]))
        elif decided is not False:
            return Outcome(decided)
    return Outcome(None, tuple(sorted(set(still))))


def _scope(policy: Policy, region: Box, case: Case) -> _Scope | None:
    """The case's scope, or None when its single-input rows leave no double of the region."""
    ivs = list(region)
    rows = []
    for row in case.rows:
        if len(row.x) != 1 or row.u or row.p:
            rows.append(row)
            continue
        ((i, k),) = row.x
        v = -row.const / k
        if k > 0:  # x <= v (or <)
            hi = float_down(v)
            if row.strict and Fraction(hi) == v:
                hi = math.nextafter(hi, -math.inf)
            bound = Interval(-math.inf, hi, False, True)
        else:
            lo = float_up(v)
            if row.strict and Fraction(lo) == v:
                lo = math.nextafter(lo, math.inf)
            bound = Interval(lo, math.inf, True, False)
        ivs[i] = ivs[i].intersect(bound)
    box = Box(tuple(ivs))
    if box.is_empty():
        return None
    reg = regions(policy, box)
    if not len(reg):
        return None
    if max(np.abs(reg.lo).max(), np.abs(reg.hi).max()) > _BIG_INPUT:
        raise Unsupported(
            "the region has inputs beyond 1e15 in magnitude (unbounded or huge "
            "domain): no useful LP bound; bound the domain"
        )
    kept = Case(tuple(rows), case.actions)
    eps = _leaf_eps(policy, reg)
    return _Scope(policy, kept, reg, eps, _block(reg, kept, eps))


def _prepare(scope: _Scope, ci: int) -> list[_Work]:
    """The leaves where the case is not empty by leaf-box arithmetic alone, with a candidate
    point where the rows hold on the whole box."""
    reg, blk, case = scope.reg, scope.block, scope.case
    lo = np.concatenate([reg.lo, -scope.eps[:, list(blk.outs)]], axis=1)
    hi = np.concatenate([reg.hi, scope.eps[:, list(blk.outs)]], axis=1)
    out = []
    for r in map(int, np.flatnonzero(blk.alive)):
        G, h, tight = blk.G[r], blk.h[r], blk.h_tight[r]
        zero = ~(G != 0).any(axis=1)
        if any(
            _constant_truth(case.rows[idx], reg, r) is False or h[idx] < 0
            for idx in np.flatnonzero(zero)
        ):
            continue  # a row without variables on this leaf is false: the case is empty
        G, h, tight = G[~zero], h[~zero], tight[~zero]
        with np.errstate(all="ignore"):
            a, b = G * lo[r], G * hi[r]
            low, high = np.minimum(a, b).sum(axis=1), np.maximum(a, b).sum(axis=1)
            slop = 2 * gamma(G.shape[1] + 1) * np.maximum(np.abs(a), np.abs(b)).sum(axis=1)
        if (low - slop > h).any():
            continue  # some row holds nowhere in the box
        w = _Work(scope, int(r), ci, G, h, lo[r], hi[r])
        if (high + slop < tight).all():
            w.point = np.clip(0.0, reg.lo[r], reg.hi[r])  # rows hold everywhere: any input
        out.append(w)
    return out


def _constant_truth(row: Row, reg: Regions, r: int) -> bool | None:
    """The exact truth of a row that has no variable on leaf row r, or None when its float
    coefficients vanished by cancellation only: then the relaxed row (0 <= h) stands in for
    it, which can only make the case larger, so a proof of emptiness stays sound."""
    if row.x or any(np.any(reg.coef[r, j] != 0) for j, _ in row.u):
        return None
    v = row.const + sum((k * Fraction(float(reg.bias[r, j])) for j, k in row.u), Fraction(0))
    v += sum((k * Fraction(float(reg.bias[r, j])) for j, k in row.p), Fraction(0))
    return bool(v < 0) if row.strict else bool(v <= 0)


def _leaf_eps(policy: Policy, reg: Regions) -> np.ndarray:
    """(L, m) rounding bound of each output's float leaf value on each leaf's box."""
    mag = np.maximum(np.abs(reg.lo), np.abs(reg.hi))
    if policy.is_discrete:
        return np.zeros(reg.bias.shape)
    eps = np.zeros(reg.bias.shape)
    for j in range(reg.bias.shape[1]):
        n_terms = np.array([len(t[j]) for t in reg.terms])
        coef = reg.coef[:, j, :]
        with np.errstate(over="ignore", invalid="ignore"):
            reach = np.abs(coef) * mag
        if (reach >= DBL_MAX / 4).any():
            raise Unsupported(
                f"output {policy.outputs[j].name!r}: an input with an unbounded "
                "(or huge) range can overflow its leaf sum; bound the domain"
            )
        eps[:, j] = rounding_bounds(reg.bias[:, j], coef, n_terms, mag)
    return eps


def _robust(
    todo: list[_Work],
    replayed: Callable[[list[tuple[_Work, np.ndarray]]], tuple[float, ...] | None],
) -> tuple[float, ...] | None:
    """Second LPs over x alone with every rounding margin taken against the violation: a
    point with positive slack there breaks the property on the float64 controller."""
    lps, keys = [], []
    for w in todo:
        reg = w.scope.reg
        n = reg.lo.shape[1]
        G, tight = w.scope.block.G[w.r][:, :n], w.scope.block.h_tight[w.r]
        nz = (G != 0).any(axis=1)
        if not nz.any():
            continue
        s = slack_lp(G[nz], tight[nz], reg.lo[w.r], reg.hi[w.r])
        if s is not None:
            lps.append(s.lp)
            keys.append(w)
    sols = maximize(lps)
    return replayed(
        [
            (w, sol.x)
            for w, sol in zip(keys, sols, strict=True)
            if sol.x is not None and sol.value > 0
        ]
    )


def _vertex_decides(w: _Work, confirm: Confirm) -> tuple[float, ...] | Literal[False] | None:
    """A knife-edge case decided exactly when all its rows with a leaf value are bounds on
    one output's leaf value u alone and its input-only rows hold on the whole leaf box: u is
    monotone in each input in float64, so over the box's doubles it ranges between its
    values at the two vertices the coefficient signs pick, both attained. Returns a witness,
    False (no input of this leaf), or None (not of that shape, or the allowed values of u
    lie strictly between the two extremes)."""
    reg, r, case = w.scope.reg, w.r, w.scope.case
    u_rows = [row for row in case.rows if row.u]
    outs = {j for row in u_rows for j, _ in row.u}
    if not u_rows or len(outs) != 1 or any(row.x or row.p or len(row.u) != 1 for row in u_rows):
        return None
    lo, hi = reg.lo[r], reg.hi[r]
    for row in case.rows:  # the input-only rows must hold at every point of the box, exactly
        if row.u:
            continue
        worst = row.const + sum(
            (k * Fraction(float(hi[i] if k > 0 else lo[i])) for i, k in row.x), Fraction(0)
        )
        worst += sum((k * Fraction(float(reg.bias[r, j])) for j, k in row.p), Fraction(0))
        if not (worst < 0 if row.strict else worst <= 0):
            return None
    (j,) = outs
    c = reg.coef[r, j]
    ends = [
        np.where(c > 0, hi, np.where(c < 0, lo, np.clip(0.0, lo, hi))),
        np.where(c > 0, lo, np.where(c < 0, hi, np.clip(0.0, lo, hi))),
    ]
    values = evaluate_in_leaves(w.scope.policy, np.array(ends), [int(reg.leaf[r])] * 2, raw=True)[
        :, j
    ]
    u_max, u_min = (Fraction(float(v)) for v in values)

    def allowed(u: Fraction) -> bool:
        return all(
            (row.u[0][1] * u + row.const < 0) if row.strict else (row.u[0][1] * u + row.const <= 0)
            for row in u_rows
        )

    for x, u in ((ends[0], u_max), (ends[1], u_min)):
        if allowed(u):
            point = tuple(float(v) for v in x)
            return point if confirm(point) else None
    # neither extreme is allowed: the allowed interval misses [u_min, u_max] unless it lies
    # strictly inside it (rows bound u from both sides there)
    below = [row for row in u_rows if row.u[0][1] > 0]  # k·u + c < 0: u below -c/k
    above = [row for row in u_rows if row.u[0][1] < 0]
    top = min((-row.const / row.u[0][1] for row in below), default=None)
    bottom = max((-row.const / row.u[0][1] for row in above), default=None)
    if (
        (top is not None and top <= u_min)
        or (bottom is not None and bottom >= u_max)
        or u_min == u_max
    ):
        return False
    return None


def _exactly(w: _Work, confirm: Confirm) -> tuple[float, ...] | Literal[False] | None:
    """A knife-edge case in exact rational arithmetic (z3, one small conjunction): the
    leaf's real box, each leaf value within its rounding bound of the exact sum, strict rows
    strict. unsat: the case is empty (False). sat: the model, rounded to doubles, if it
    confirms; else None (the answer depends on float rounding)."""
    reg, r, case, eps = w.scope.reg, w.r, w.scope.case, w.scope.eps
    n = reg.lo.shape[1]
    x = [z3.Real(f"x{i}") for i in range(n)]
    solver = z3.Solver()
    solver.set("timeout", 20000)  # one small conjunction: milliseconds, unless starved
    for i in range(n):
        solver.add(x[i] >= real(float(reg.lo[r, i])), x[i] <= real(float(reg.hi[r, i])))
    u: dict[int, z3.ArithRef] = {}
    for j in sorted({j for row in case.rows for j, _ in row.u}):
        exact = real(float(reg.bias[r, j])) + z3.Sum(
            [real(float(c)) * x[i] for i, c in enumerate(reg.coef[r, j]) if c != 0] + [real(0)]
        )
        u[j] = z3.Real(f"u{j}")
        e = real(float(eps[r, j]))
        solver.add(u[j] >= exact - e, u[j] <= exact + e)
    for row in case.rows:
        expr = real(row.const) + z3.Sum(
            [real(k) * x[i] for i, k in row.x]
            + [real(k) * u[j] for j, k in row.u]
            + [real(k) * real(float(reg.bias[r, j])) for j, k in row.p]
            + [real(0)]
        )
        solver.add(expr < 0 if row.strict else expr <= 0)
    verdict = solver.check()
    if verdict == z3.unsat:
        return False
    if verdict != z3.sat:
        return None
    model = solver.model()
    point = []
    for v in x:
        val = model.eval(v, model_completion=True)
        point.append(float(Fraction(val.numerator_as_long(), val.denominator_as_long())))
    clipped = tuple(float(v) for v in np.clip(point, reg.lo[r], reg.hi[r]))
    return clipped if confirm(clipped) else None


def assumption_empty(policy: Policy, region: Box, prop: Property) -> bool:
    """Whether no double input of the region satisfies the assumption (proved by LPs; False
    when an input satisfying it is found or the question stays open)."""

    def satisfies(point: tuple[float, ...]) -> bool:
        x = np.array(point)
        return bool(region.contains(x)) and holds(
            prop.assume, {("x", i): Fraction(v) for i, v in enumerate(point)}
        )

    found = find_violation(policy, region, prop, nnf(prop.assume), satisfies)
    return found.witness is None and not found.open_leaves
