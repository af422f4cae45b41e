"""An independent model of property expressions for testing verify's parser and checker.

Tests build properties as small ASTs here (``Lin``, ``Cmp``, ``Act``, ``Bool``, ``Neg``,
``All``, ``Some``), render them to the text of README "Property files" and evaluate them
themselves, exactly, with Fractions of the reference evaluator's float64 values. Nothing
here imports verify: the expected truth never comes from the code under test.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from itertools import product

import numpy as np

from icct.ir import (
    Box,
    ConstantLeaf,
    Input,
    Interval,
    LinearLeaf,
    Policy,
    evaluate,
    leaf_boxes,
    leaf_index,
)

IDENT = re.compile(r"[^\W\d]\w*\Z")
KEYWORDS = {"and", "or", "not", "true", "false", "prob", "action"}


# ---------------------------------------------------------------------------- numbers


def dec(q: Fraction | float | int) -> str:
    """The exact decimal text of q (whose denominator must be 2^a·5^b): positional when
    short, else scientific (d.ddd...e-k, so tiny doubles stay within the parser's limits
    on digits and exponents), else ``N / D`` (a product of doubles can need more digits
    than the parser reads in one number)."""
    q = Fraction(q)
    sign = "-" if q < 0 else ""
    q = abs(q)
    den, k = q.denominator, 0
    for p in (2, 5):
        while den % p == 0:
            den //= p
    if den != 1:
        raise ValueError(f"{q} has no finite decimal expansion")
    while (q * 10**k).denominator != 1:
        k += 1
    digits = str(q.numerator * 10**k // q.denominator)  # q = digits · 10^-k
    if k == 0:
        return sign + digits
    positional = digits.rjust(k + 1, "0")
    positional = f"{positional[:-k]}.{positional[-k:]}".rstrip("0").rstrip(".")
    if len(positional) <= 60:
        return sign + positional
    stripped = digits.rstrip("0")
    exponent = len(digits) - 1 - k  # q = d.ddd · 10^exponent
    mantissa = stripped[0] + ("." + stripped[1:] if len(stripped) > 1 else "")
    if len(mantissa) <= 900 and abs(exponent) <= 900:
        return f"{sign}{mantissa}e{exponent}"
    return f"{sign}{q.numerator} / {q.denominator}"


def float_down(q: Fraction) -> float:
    """Largest double <= q (independent of verify.smt)."""
    f = float(q)
    while Fraction(f) > q:
        f = math.nextafter(f, -math.inf)
    while Fraction(math.nextafter(f, math.inf)) <= q:
        f = math.nextafter(f, math.inf)
    return f


def float_up(q: Fraction) -> float:
    """Smallest double >= q."""
    return -float_down(-q)


# ---------------------------------------------------------------------------- the AST


def name_text(name: str) -> str:
    """A name as written in an expression (backquotes when not a plain identifier)."""
    if IDENT.match(name) and name not in KEYWORDS:
        return name
    return f"`{name}`"


def prob_key(action: str) -> str:
    return f'prob("{action}")'


@dataclass(frozen=True)
class Lin:
    """sum(coef · name) + const; names are inputs, outputs or prob keys."""

    terms: tuple[tuple[str, Fraction], ...] = ()
    const: Fraction = Fraction(0)

    def text(self) -> str:
        parts = []
        for name, c in self.terms:
            ref = name if name.startswith("prob(") else name_text(name)
            parts.append(ref if c == 1 else f"-{ref}" if c == -1 else f"{dec(c)} * {ref}")
        if self.const != 0 or not parts:
            parts.append(dec(self.const))
        return " + ".join(parts)

    def minus(self, other: Lin) -> dict[str, Fraction]:
        out: dict[str, Fraction] = {}
        for name, c in self.terms:
            out[name] = out.get(name, Fraction(0)) + c
        for name, c in other.terms:
            out[name] = out.get(name, Fraction(0)) - c
        return {k: v for k, v in out.items() if v != 0}

    def exact(self, env: Mapping[str, Fraction]) -> Fraction:
        return self.const + sum((c * env[n] for n, c in self.terms), Fraction(0))

    def names(self) -> set[str]:
        return {n for n, _ in self.terms}


def var(name: str, coef: Fraction | int = 1) -> Lin:
    return Lin(((name, Fraction(coef)),))


def num(value: Fraction | float | int) -> Lin:
    return Lin((), Fraction(value))


OPS = {
    "<=": lambda a, b: a <= b,
    "<": lambda a, b: a < b,
    ">=": lambda a, b: a >= b,
    ">": lambda a, b: a > b,
    "==": lambda a, b: a == b,
}


@dataclass(frozen=True)
class Cmp:
    lhs: Lin
    op: str
    rhs: Lin


@dataclass(frozen=True)
class Chain:
    """lin0 op0 lin1 op1 lin2 ...: every adjacent comparison holds."""

    items: tuple[Lin, ...]
    ops: tuple[str, ...]


@dataclass(frozen=True)
class Act:
    name: str
    positive: bool = True


@dataclass(frozen=True)
class Bool:
    value: bool


@dataclass(frozen=True)
class Neg:
    arg: Spec


@dataclass(frozen=True)
class All:
    args: tuple[Spec, ...]


@dataclass(frozen=True)
class Some:
    args: tuple[Spec, ...]


Spec = Cmp | Chain | Act | Bool | Neg | All | Some


def render(f: Spec, parens: bool = False) -> str:
    """The expression text, with the parentheses precedence needs (all of them if
    ``parens``)."""

    def wrap(s: str, need: bool) -> str:
        return f"({s})" if need or parens else s

    if isinstance(f, Cmp):
        return f"{f.lhs.text()} {f.op} {f.rhs.text()}"
    if isinstance(f, Chain):
        out = f.items[0].text()
        for op, item in zip(f.ops, f.items[1:], strict=True):
            out += f" {op} {item.text()}"
        return out
    if isinstance(f, Act):
        return f'action {"==" if f.positive else "!="} "{f.name}"'
    if isinstance(f, Bool):
        return "true" if f.value else "false"
    if isinstance(f, Neg):
        return "not " + wrap(render(f.arg, parens), isinstance(f.arg, All | Some))
    if isinstance(f, All):
        return " and ".join(wrap(render(a, parens), isinstance(a, Some)) for a in f.args)
    return " or ".join(wrap(render(a, parens), False) for a in f.args)


def truth(f: Spec, env: Mapping[str, Fraction], action: str | None = None) -> bool:
    """Exact truth of f; env maps names (and prob keys) to Fractions."""
    if isinstance(f, Cmp):
        return OPS[f.op](f.lhs.exact(env), f.rhs.exact(env))
    if isinstance(f, Chain):
        vals = [it.exact(env) for it in f.items]
        return all(OPS[op](a, b) for op, a, b in zip(f.ops, vals, vals[1:], strict=False))
    if isinstance(f, Act):
        return (action == f.name) == f.positive
    if isinstance(f, Bool):
        return f.value
    if isinstance(f, Neg):
        return not truth(f.arg, env, action)
    if isinstance(f, All):
        return all(truth(a, env, action) for a in f.args)
    return any(truth(a, env, action) for a in f.args)


def names_in(f: Spec) -> set[str]:
    if isinstance(f, Cmp):
        return f.lhs.names() | f.rhs.names()
    if isinstance(f, Chain):
        return set().union(*(it.names() for it in f.items))
    if isinstance(f, Neg):
        return names_in(f.arg)
    if isinstance(f, All | Some):
        return set().union(*(names_in(a) for a in f.args))
    return set()


# ---------------------------------------------------------------------------- evaluation


def columns(policy: Policy, X: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
    """Every name's float64 value per row (inputs, deployed outputs or probabilities),
    and the deployed action index per row (discrete)."""
    X = np.asarray(X, dtype=np.float64).reshape(-1, len(policy.inputs))
    cols = {inp.name: X[:, i] for i, inp in enumerate(policy.inputs)}
    if policy.is_discrete:
        probs = evaluate(policy, X, raw=True)
        for k, a in enumerate(policy.actions or ()):
            cols[prob_key(a)] = probs[:, k]
        return cols, evaluate(policy, X)
    Y = evaluate(policy, X)
    for j, out in enumerate(policy.outputs):
        cols[out.name] = Y[:, j]
    return cols, None


def env_of(policy: Policy, x: Sequence[float]) -> tuple[dict[str, Fraction], str | None, bool]:
    """Exact values at one input: (env, deployed action name, every output finite)."""
    cols, act = columns(policy, np.array([x], dtype=np.float64))
    finite = all(math.isfinite(float(v[0])) for v in cols.values())
    env = {k: Fraction(float(v[0])) for k, v in cols.items() if math.isfinite(float(v[0]))}
    action = None if act is None else (policy.actions or ())[int(act[0])]
    return env, action, finite


def truth_rows(
    f: Spec,
    cols: Mapping[str, np.ndarray],
    action: np.ndarray | None,
    actions: Sequence[str] | None,
) -> np.ndarray:
    """Exact truth of f on every row: float screening, exact Fractions where it is close."""
    rows = len(next(iter(cols.values())))

    def lin_rows(lhs: Lin, rhs: Lin, op: str) -> np.ndarray:
        diff = lhs.minus(rhs)
        const = lhs.const - rhs.const
        v = np.full(rows, float(const))
        size = np.full(rows, abs(float(const)))
        for n, c in diff.items():
            v = v + float(c) * cols[n]
            size = size + abs(float(c)) * np.abs(cols[n])
        sure = np.abs(v) > 1e-9 * size + 1e-300
        res = OPS[op](v, 0.0) & sure
        for r in np.flatnonzero(~sure):
            exact = const + sum(
                (c * Fraction(float(cols[n][r])) for n, c in diff.items()), Fraction(0)
            )
            res[r] = OPS[op](exact, 0)
        return res

    if isinstance(f, Cmp):
        return lin_rows(f.lhs, f.rhs, f.op)
    if isinstance(f, Chain):
        out = np.ones(rows, dtype=bool)
        for op, a, b in zip(f.ops, f.items, f.items[1:], strict=False):
            out &= lin_rows(a, b, op)
        return out
    if isinstance(f, Act):
        assert action is not None and actions is not None
        return (action == list(actions).index(f.name)) == f.positive
    if isinstance(f, Bool):
        return np.full(rows, f.value)
    if isinstance(f, Neg):
        return ~truth_rows(f.arg, cols, action, actions)
    parts = [truth_rows(a, cols, action, actions) for a in f.args]
    return np.logical_and.reduce(parts) if isinstance(f, All) else np.logical_or.reduce(parts)


def violations(policy: Policy, X: np.ndarray, assume: Spec, guarantee: Spec) -> np.ndarray:
    """Rows of X (all inside the region) where assume holds and guarantee fails."""
    if len(X) == 0:
        return X
    cols, action = columns(policy, X)
    bad = truth_rows(assume, cols, action, policy.actions) & ~truth_rows(
        guarantee, cols, action, policy.actions
    )
    nonfinite = np.zeros(len(X), dtype=bool)
    for n in names_in(guarantee):
        nonfinite |= ~np.isfinite(cols[n])
    return X[bad | (nonfinite & truth_rows(assume, cols, action, policy.actions))]


# ---------------------------------------------------------------------------- regions


def bounded(policy: Policy, bounds: Sequence[tuple[float, float]]) -> Policy:
    """The same tree with every unbounded domain end replaced by the given one."""
    inputs = []
    for inp, (lo, hi) in zip(policy.inputs, bounds, strict=True):
        low = lo if inp.low is None else inp.low
        high = hi if inp.high is None else inp.high
        if low > high:
            low, high = high, low
        inputs.append(Input(inp.name, inp.unit, low, high, inp.role))
    return Policy(policy.name, inputs, policy.outputs, policy.nodes, actions=policy.actions)


def closed_box(
    policy: Policy, lows: Sequence[float | None], highs: Sequence[float | None]
) -> Box | None:
    """Declared domain ∩ the closed float box; None when it holds no double."""
    ivs = []
    for inp, lo, hi in zip(policy.inputs, lows, highs, strict=True):
        a = max(x for x in (inp.low, lo, -math.inf) if x is not None)
        b = min(x for x in (inp.high, hi, math.inf) if x is not None)
        if not a <= b:
            return None
        ivs.append(Interval(a, b, math.isfinite(a), math.isfinite(b)))
    return Box(tuple(ivs))


def float_leaf_boxes(policy: Policy, box: Box) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """(leaf, lowest doubles, highest doubles) of every leaf some double of box reaches."""
    out = []
    for leaf, lbox in leaf_boxes(policy, box).items():
        bounds = np.array([iv.float_bounds() for iv in lbox], dtype=np.float64)
        out.append((leaf, bounds[:, 0], bounds[:, 1]))
    return out


def vertex_extremes(policy: Policy, box: Box, j: int) -> tuple[float, float]:
    """Min and max of deployed output j over the doubles of box: every leaf's linear form
    is monotone per input, so its extremes sit at the sign-chosen vertex of its float box;
    evaluated by the reference evaluator (and the vertex checked to reach the leaf)."""
    values = []
    for leaf, lo, hi in float_leaf_boxes(policy, box):
        node = policy.nodes[leaf]
        coef = np.zeros(len(policy.inputs))
        if isinstance(node, LinearLeaf):
            for t in node.outputs[j].terms:
                coef[t.feature] = t.coef
        else:
            assert isinstance(node, ConstantLeaf)
        for sign in (1.0, -1.0):
            x = np.where(sign * coef > 0, hi, lo)
            assert leaf_index(policy, x) == leaf
            values.append(float(evaluate(policy, x)[j]))
    return min(values), max(values)


def real_extremes(policy: Policy, box: Box, j: int) -> tuple[Fraction, Fraction] | None:
    """Min and max of output j over the doubles of box in exact real arithmetic (the leaf
    sum without float rounding), for identity and clip outputs; None for tanh_affine."""
    t = policy.outputs[j].transform
    if t.kind == "tanh_affine":
        return None
    values = []
    for leaf, lo, hi in float_leaf_boxes(policy, box):
        node = policy.nodes[leaf]
        for sign in (1, -1):
            if isinstance(node, ConstantLeaf):
                u = Fraction(node.values[j])
            else:
                assert isinstance(node, LinearLeaf)
                out = node.outputs[j]
                u = Fraction(out.bias) + sum(
                    (
                        Fraction(term.coef)
                        * Fraction(
                            float(hi[term.feature] if sign * term.coef > 0 else lo[term.feature])
                        )
                        for term in out.terms
                    ),
                    Fraction(0),
                )
            if t.kind == "clip":
                u = min(max(u, Fraction(t.low)), Fraction(t.high))  # type: ignore[arg-type]
            values.append(u)
    return min(values), max(values)


def leaf_corners(policy: Policy, box: Box, limit: int = 4000) -> np.ndarray:
    """Every corner of every leaf's float box within box (the likeliest extremes), plus
    the doubles right next to each corner inside the box."""
    rows = []
    for _, lo, hi in float_leaf_boxes(policy, box):
        for corner in product(*zip(lo, hi, strict=True)):
            rows.append(corner)
        inner_lo = np.minimum(np.nextafter(lo, np.inf), hi)
        inner_hi = np.maximum(np.nextafter(hi, -np.inf), lo)
        rows.append(tuple(inner_lo))
        rows.append(tuple(inner_hi))
        if len(rows) > limit:
            break
    return np.array(rows, dtype=np.float64).reshape(-1, len(policy.inputs))


def dense_samples(
    policy: Policy, box: Box, rng: np.random.Generator, count: int = 600
) -> np.ndarray:
    """Uniform doubles of a bounded box, its leaf-box corners, and every split threshold
    with its float neighbours, all inside box."""
    lo = np.array([iv.float_bounds()[0] for iv in box])
    hi = np.array([iv.float_bounds()[1] for iv in box])
    U = rng.uniform(lo, hi, size=(count, len(lo)))
    probes = []
    for node in policy.nodes:
        if hasattr(node, "threshold"):
            for v in (
                math.nextafter(node.threshold, -math.inf),
                node.threshold,
                math.nextafter(node.threshold, math.inf),
            ):
                rows = rng.uniform(lo, hi, size=(3, len(lo)))
                rows[:, node.feature] = v
                probes.append(rows)
    X = np.concatenate([U, leaf_corners(policy, box), *probes])
    return X[box.contains(X)]
