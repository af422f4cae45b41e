"""The SMT encoding: a policy and a property as z3 linear real arithmetic.

The tree is an If-then-else term per output over real input variables. Inputs are
float64, and the encoding keeps z3 to the reals that behave like them: the region's
bounds are its extreme doubles, and for every split threshold t the open gap between t
and its float neighbour on the false side (``x <= t``) or true side (``x < t``), which
holds no double, is excluded. So every real model lies in the closed float box of the leaf
it reaches.

The leaf value ``u`` is exact rational arithmetic there, while the controller computes it
in float64. Each linear leaf therefore gets a rounding bound ε (a standard bound for a sum
of k products evaluated left to right over the region) and the output is a free variable
within ε of the exact value: a proof covers the float result whatever the rounding, and
a model is only a candidate, replayed on the reference evaluator by the caller.

Transforms: identity and clip are exact (clip as If-then-else). tanh_affine is monotone,
so a comparison of one tanh_affine output with a constant becomes the exactly equivalent
comparison of its float leaf value with a float threshold (``verify.rounding``); a
tanh_affine output inside a larger linear expression is not decidable this way and is
reported as unsupported (status unknown), never approximated.
"""

from __future__ import annotations

import math
from fractions import Fraction

import z3

from icct.ir import (
    Box,
    CategoricalLeaf,
    Policy,
    Split,
    Transform,
    leaf_table,
)
from icct.ir.floats import DBL_MAX

from .expressions import ActionIs, And, Compare, Const, Formula, Linear, Not, Or, Var, nnf
from .rounding import leaf_value_condition, rounding_bound


class Unsupported(Exception):
    """A construct the encoding cannot decide exactly; the message says which."""


def real(x: float | Fraction) -> z3.ArithRef:
    """The exact rational value of a double (or a Fraction) as a z3 constant."""
    q = Fraction(x)
    return z3.RealVal(f"{q.numerator}/{q.denominator}")


def pow2_up(q: Fraction) -> Fraction:
    """The smallest power of two >= q (0 for 0): a bound with a short z3 representation."""
    if q <= 0:
        return Fraction(0)
    e = q.numerator.bit_length() - q.denominator.bit_length()
    p = Fraction(2) ** e
    while p < q:
        p *= 2
    return p


class Encoding:
    """The z3 terms of one policy over one region (built lazily, per quantity used).

    ``inputs``: z3 terms to use as the policy's inputs (default fresh variables x0, x1, ...);
    ``tag`` goes into the names of the variables it creates, so several encodings (one per
    closed-loop step) share a solver. ``uniform_rounding``: one rounding bound for every leaf
    of an output, the largest leaf bound rounded up to a power of two (looser, but z3's
    simplex is much faster on it once steps are chained) instead of one bound per leaf."""

    def __init__(
        self,
        policy: Policy,
        region: Box,
        *,
        inputs: list[z3.ArithRef] | None = None,
        tag: str = "",
        uniform_rounding: bool = False,
    ) -> None:
        self.policy, self.region, self.tag = policy, region, tag
        self.uniform_rounding = uniform_rounding
        self.x = (
            inputs if inputs is not None else [z3.Real(f"x{i}") for i in range(len(policy.inputs))]
        )
        self._terms: dict[Var | str | tuple[str, int], z3.ExprRef] = {}
        self.constraints: list[z3.BoolRef] = []
        for i, iv in enumerate(region):
            lo, hi = iv.float_bounds()
            self.constraints += [self.x[i] >= real(lo), self.x[i] <= real(hi)]
        for node in policy.nodes:
            if isinstance(node, Split):
                t = float(node.threshold)
                x = self.x[node.feature]
                if node.op == "<=":
                    above = math.nextafter(t, math.inf)
                    if math.isfinite(above):
                        self.constraints.append(z3.Or(x <= real(t), x >= real(above)))
                else:
                    below = math.nextafter(t, -math.inf)
                    if math.isfinite(below):
                        self.constraints.append(z3.Or(x <= real(below), x >= real(t)))
        self.magnitudes = [max(abs(lo), abs(hi)) for lo, hi in (iv.float_bounds() for iv in region)]

    def _tree(self, leaf_term: dict[int, z3.ExprRef]) -> z3.ExprRef:
        """If-then-else over the splits, bottom-up (children have larger ids)."""
        term: dict[int, z3.ExprRef] = dict(leaf_term)
        for i in range(len(self.policy.nodes) - 1, -1, -1):
            node = self.policy.nodes[i]
            if isinstance(node, Split):
                x, t = self.x[node.feature], real(node.threshold)
                cond = x <= t if node.op == "<=" else x < t
                term[i] = z3.If(cond, term[node.true], term[node.false])
        return term[0]

    def _leaves(self) -> list[int]:
        return [i for i, n in enumerate(self.policy.nodes) if not isinstance(n, Split)]

    def leaf_value(self, j: int) -> tuple[z3.ExprRef, z3.ExprRef]:
        """Exact leaf value of output j and its float rounding bound, as tree terms."""
        values: dict[int, z3.ExprRef] = {}
        bounds: dict[int, Fraction] = {}
        table = leaf_table(self.policy)
        for i in self._leaves():
            r = table.row[i]
            bias, terms = float(table.bias[r, j]), table.terms[r][j]
            expr: z3.ArithRef = real(bias)
            for feature, coef in terms:
                expr = expr + real(coef) * self.x[feature]
                reach = abs(coef) * self.magnitudes[feature]
                if coef != 0 and not reach < DBL_MAX / 4:
                    raise Unsupported(
                        f"output {self.policy.outputs[j].name!r}: an input with "
                        "an unbounded (or huge) range can overflow its leaf sum; "
                        "bound the domain"
                    )
            values[i] = expr
            bounds[i] = rounding_bound(
                bias, [c for _, c in terms], [self.magnitudes[f] for f, _ in terms]
            )
        if self.uniform_rounding:
            eps = real(pow2_up(max(bounds.values(), default=Fraction(0))))
            return self._tree(values), eps
        return self._tree(values), self._tree({i: real(e) for i, e in bounds.items()})

    def float_value(self, j: int) -> z3.ArithRef:
        """A variable standing for output j's float64 leaf value (within ε of the exact)."""
        key = ("y", j)
        if key not in self._terms:
            exact, eps = self.leaf_value(j)
            u = z3.Real(f"u{self.tag}_{j}" if self.tag else f"u{j}")
            self.constraints += [u >= exact - eps, u <= exact + eps]
            self._terms[key] = u
        return self._terms[key]

    def output(self, j: int) -> z3.ArithRef:
        """The deployed output j (identity or clip; tanh_affine only via ``compare``)."""
        t = self.policy.outputs[j].transform
        u = self.float_value(j)
        if t.kind == "identity":
            return u
        if t.kind == "clip":
            lo, hi = map(real, t.ends())
            return z3.If(u < lo, lo, z3.If(u > hi, hi, u))
        raise Unsupported(
            f"tanh_affine output {self.policy.outputs[j].name!r} inside a linear "
            "expression: state its bounds alone (e.g. "
            f"{self.policy.outputs[j].name} <= 1.5)"
        )

    def prob(self, k: int) -> z3.ArithRef:
        key = ("p", k)
        if key not in self._terms:
            values = {}
            for i in self._leaves():
                node = self.policy.nodes[i]
                assert isinstance(node, CategoricalLeaf)
                values[i] = real(node.probs[k])
            self._terms[key] = self._tree(values)
        return self._terms[key]

    def action(self) -> z3.ArithRef:
        if "action" not in self._terms:
            values = {}
            for i in self._leaves():
                node = self.policy.nodes[i]
                assert isinstance(node, CategoricalLeaf)
                values[i] = z3.IntVal(
                    max(range(len(node.probs)), key=lambda a: (node.probs[a], -a))
                )
            self._terms["action"] = self._tree(values)
        return self._terms["action"]

    def linear(self, lin: Linear) -> z3.ArithRef:
        expr: z3.ArithRef = real(lin.const)
        for (kind, idx), coef in lin.terms:
            v = self.x[idx] if kind == "x" else self.output(idx) if kind == "y" else self.prob(idx)
            expr = expr + real(coef) * v
        return expr

    def formula(self, f: Formula, margin: Fraction = Fraction(0)) -> z3.BoolRef:
        """``f`` (in negation normal form) as z3; each inequality must hold by ``margin``."""
        if isinstance(f, Const):
            return z3.BoolVal(f.value)
        if isinstance(f, ActionIs):
            same = self.action() == f.action
            return same if f.positive else z3.Not(same)
        if isinstance(f, And):
            return z3.And([self.formula(a, margin) for a in f.args])
        if isinstance(f, Or):
            return z3.Or([self.formula(a, margin) for a in f.args])
        if isinstance(f, Not):
            raise AssertionError("formula must be in negation normal form")
        return self.compare(f, margin)

    def compare(self, f: Compare, margin: Fraction) -> z3.BoolRef:
        tanh_vars = [
            v
            for v, _ in f.lin.terms
            if v[0] == "y" and self.policy.outputs[v[1]].transform.kind == "tanh_affine"
        ]
        if tanh_vars and len(f.lin.terms) == 1:
            return self.tanh_compare(f, margin)
        e = self.linear(f.lin)
        m = real(margin)
        if f.op == "==":
            return e == 0
        return e + m <= 0 if (f.op == "<=" or margin) else e < 0

    def tanh_compare(self, f: Compare, margin: Fraction) -> z3.BoolRef:
        """``k·y + c op 0`` for one tanh_affine output y, as the equivalent comparison of its
        float leaf value with a float threshold."""
        (((_, j), k),) = f.lin.terms
        v = -f.lin.const / k
        op = f.op if k > 0 else {"<=": ">=", "<": ">", "==": "=="}[f.op]
        t = self.policy.outputs[j].transform
        u = self.float_value(j)
        m = real(margin)
        if op == "==":
            return z3.And(self._tanh_atom(u, "<=", v, t, m), self._tanh_atom(u, ">=", v, t, m))
        return self._tanh_atom(u, op, v, t, m)

    @staticmethod
    def _tanh_atom(
        u: z3.ArithRef, op: str, v: Fraction, t: Transform, m: z3.ArithRef
    ) -> z3.BoolRef:
        cond = leaf_value_condition(t, op, v)
        if isinstance(cond, bool):
            return z3.BoolVal(cond)
        rel, edge = cond
        e = real(edge)
        return {"<": u + m < e, "<=": u + m <= e, ">": u - m > e, ">=": u - m >= e}[rel]


def find_violation(
    policy: Policy,
    region: Box,
    assume: Formula,
    guarantee: Formula,
    timeout: float,
    margin: Fraction = Fraction(0),
) -> tuple[str, list[float] | None, str | None]:
    """Search for an input of ``region`` with ``assume`` and not ``guarantee``.

    Returns ("unsat", None, None) when there is none (the property holds for the float64
    controller), ("sat", x, None) with a candidate input rounded to doubles, or
    ("unknown", None, reason). ``margin`` > 0 asks for a violation that holds with that
    slack in every inequality, which survives rounding the model to doubles.
    """
    enc = Encoding(policy, region)
    try:
        goal = z3.And(enc.formula(nnf(assume), margin), enc.formula(nnf(guarantee, True), margin))
    except Unsupported as exc:
        return "unknown", None, str(exc)
    solver = z3.Solver()
    solver.set("timeout", max(1, int(timeout * 1000)))
    solver.add(*enc.constraints, goal)
    verdict = solver.check()
    if verdict == z3.unsat:
        return "unsat", None, None
    if verdict == z3.unknown:
        return "unknown", None, f"z3: {solver.reason_unknown()}"
    model = solver.model()
    x = []
    for var in enc.x:
        val = model.eval(var, model_completion=True)
        q = Fraction(val.numerator_as_long(), val.denominator_as_long())
        x.append(float(q))
    return "sat", x, None
