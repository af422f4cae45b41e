"""The property expression language: a small whitelist parser into linear formulas.

Grammar (README "Property files")::

    formula    := disjunct ("or" disjunct)*
    disjunct   := negation ("and" negation)*
    negation   := "not" negation | comparison
    comparison := sum (("<=" | "<" | ">=" | ">" | "==" | "!=") sum)*   chains: 0 <= x <= 1
    sum        := product (("+" | "-") product)*
    product    := unary (("*" | "/") unary)*       one side of "*" and the divisor constant
    unary      := ("-" | "+") unary | atom
    atom       := number | name | `any name` | "prob" "(" string ")" | string
                | "true" | "false" | "(" formula ")"

Names are the policy's inputs and outputs (a name that is not an identifier, or that is
one of the keywords, is written in backquotes); for discrete policies ``action`` compares
with an action name (``action == "brake"``, ``!=``) and ``prob("brake")`` is that action's
probability in the leaf. Numbers are read exactly as the decimals written (``0.1`` is one
tenth, not the double nearest it), so comparisons with the policy's float64 values are exact.
Nothing is ever evaluated as Python; anything outside the grammar, anything unknown and
anything non-linear is rejected with the column it starts at.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from fractions import Fraction
from typing import Literal, NoReturn

from icct.ir import Policy

from .errors import PropertyError

VarKind = Literal["x", "y", "p"]  # input, deployed output, action probability
Var = tuple[VarKind, int]
KEYWORDS = frozenset({"and", "or", "not", "true", "false", "prob", "action"})
QUOTE_LIMIT = 120  # characters of the expression an error message quotes
MAX_NESTING = 100  # parentheses, "not" and signs; deeper is refused, not a RecursionError
MAX_EXPONENT = 1000  # |decimal exponent| of a number; 1e999999999 would need a huge integer
MAX_DIGITS = 1000


@dataclass(frozen=True)
class Linear:
    """sum(coef · var) + const, with exact rational coefficients; terms sorted by var."""

    terms: tuple[tuple[Var, Fraction], ...]
    const: Fraction

    @staticmethod
    def constant(value: Fraction) -> Linear:
        return Linear((), value)

    @staticmethod
    def var(v: Var) -> Linear:
        return Linear(((v, Fraction(1)),), Fraction(0))

    def scale(self, k: Fraction) -> Linear:
        if k == 0:
            return Linear.constant(Fraction(0))
        return Linear(tuple((v, c * k) for v, c in self.terms), self.const * k)

    def add(self, other: Linear) -> Linear:
        coefs: dict[Var, Fraction] = dict(self.terms)
        for v, c in other.terms:
            coefs[v] = coefs.get(v, Fraction(0)) + c
        return Linear(
            tuple(sorted((v, c) for v, c in coefs.items() if c != 0)), self.const + other.const
        )

    def value(self, env: Mapping[Var, Fraction]) -> Fraction:
        return self.const + sum((c * env[v] for v, c in self.terms), Fraction(0))

    def kinds(self) -> set[VarKind]:
        return {v[0] for v, _ in self.terms}


@dataclass(frozen=True)
class Compare:
    """``lin op 0`` with op one of ``<=``, ``<``, ``==``."""

    lin: Linear
    op: Literal["<=", "<", "=="]


@dataclass(frozen=True)
class ActionIs:
    """The deployed action is (``positive``) or is not ``action`` (an index)."""

    action: int
    positive: bool = True


@dataclass(frozen=True)
class Const:
    value: bool


@dataclass(frozen=True)
class Not:
    arg: Formula


@dataclass(frozen=True)
class And:
    args: tuple[Formula, ...]


@dataclass(frozen=True)
class Or:
    args: tuple[Formula, ...]


Formula = Compare | ActionIs | Const | Not | And | Or

_TOKEN = re.compile(
    r"""
    (?P<space>\s+)
  | (?P<number>(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?)
  | (?P<name>[^\W\d]\w*)
  | (?P<quoted>`[^`]*`)
  | (?P<string>"[^"\\]*"|'[^'\\]*')
  | (?P<op><=|>=|==|!=|<|>|\+|-|\*|/|\(|\))
""",
    re.VERBOSE,
)
_HINTS = {
    ".": "attribute access is not allowed",
    "[": "indexing is not allowed",
    "=": "use == for equality",
    "&": "write 'and'",
    "|": "write 'or'",
    "!": "write 'not' (or != )",
    "*": "powers are not allowed (the language is linear)",
}


@dataclass(frozen=True)
class _Token:
    kind: str
    text: str
    col: int  # 1-based


def _tokens(text: str, fail: _Fail) -> list[_Token]:
    out: list[_Token] = []
    pos = 0
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None or m.end() == pos:
            ch = text[pos]
            hint = _HINTS.get(ch)
            fail(pos + 1, f"unexpected {ch!r}" + (f": {hint}" if hint else ""))
        assert m is not None
        kind = m.lastgroup or ""
        if kind == "op" and m.group() == "*" and text.startswith("**", pos):
            fail(pos + 1, "'**': powers are not allowed (the language is linear)")
        if kind != "space":
            out.append(_Token(kind, m.group(), pos + 1))
        pos = m.end()
    out.append(_Token("end", "", len(text) + 1))
    return out


class _Fail:
    """Raises a PropertyError that quotes the text and the column."""

    def __init__(self, where: str, text: str) -> None:
        self.where, self.text = where, text

    def __call__(self, col: int, message: str) -> NoReturn:
        text = self.text
        if len(text) > QUOTE_LIMIT:  # quote the neighbourhood of the column, not all of it
            start = max(0, min(col - 1 - QUOTE_LIMIT // 2, len(text) - QUOTE_LIMIT))
            text = (
                ("..." if start else "")
                + text[start : start + QUOTE_LIMIT]
                + ("..." if start + QUOTE_LIMIT < len(text) else "")
            )
        raise PropertyError(f"{self.where}: {message} at column {col} of {text!r}")


@dataclass(frozen=True)
class _Num:
    """An arithmetic value while parsing (a linear form) or an action / string operand."""

    lin: Linear | None = None
    action: bool = False
    string: str | None = None


Value = _Num | Formula


class _Parser:
    def __init__(self, policy: Policy, text: str, where: str, allow: set[VarKind]) -> None:
        self.policy, self.text, self.allow = policy, text, allow
        self.fail = _Fail(where, text)
        self.toks = _tokens(text, self.fail)
        self.i = 0
        self.depth = 0
        self.names = self._names()

    def _names(self) -> dict[str, Var]:
        names: dict[str, Var] = {}
        for i, inp in enumerate(self.policy.inputs):
            names[inp.name] = ("x", i)
        for j, out in enumerate(self.policy.outputs):
            names[out.name] = ("y", j)
        return names

    # token helpers
    def peek(self) -> _Token:
        return self.toks[self.i]

    def take(self) -> _Token:
        tok = self.toks[self.i]
        self.i += 1
        return tok

    def accept(self, text: str) -> bool:
        tok = self.peek()
        if tok.text == text and tok.kind in ("op", "name"):
            self.i += 1
            return True
        return False

    def expect(self, text: str, after: _Token) -> None:
        if not self.accept(text):
            tok = self.peek()
            found = "the end" if tok.kind == "end" else repr(tok.text)
            self.fail(tok.col, f"expected {text!r} (opened at column {after.col}), found {found}")

    # grammar
    def parse(self) -> Formula:
        if self.peek().kind == "end":
            self.fail(1, "empty expression")
        f = self.formula()
        tok = self.peek()
        if tok.kind != "end":
            self.fail(tok.col, f"unexpected {tok.text!r}")
        return self.as_formula(f, self.toks[0])

    def formula(self) -> Value:
        start = self.peek()
        left = self.disjunct()
        if self.peek().text != "or" or self.peek().kind != "name":
            return left
        args = [self.as_formula(left, start)]
        while self.accept("or"):
            tok = self.peek()
            args.append(self.as_formula(self.disjunct(), tok))
        return Or(tuple(args))

    def disjunct(self) -> Value:
        start = self.peek()
        left = self.negation()
        if self.peek().text != "and" or self.peek().kind != "name":
            return left
        args = [self.as_formula(left, start)]
        while self.accept("and"):
            tok = self.peek()
            args.append(self.as_formula(self.negation(), tok))
        return And(tuple(args))

    def nest(self, tok: _Token) -> None:
        self.depth += 1
        if self.depth > MAX_NESTING:
            self.fail(tok.col, f"nested more than {MAX_NESTING} levels deep")

    def negation(self) -> Value:
        tok = self.peek()
        if tok.kind == "name" and tok.text == "not":
            self.take()
            self.nest(tok)
            nxt = self.peek()
            result = Not(self.as_formula(self.negation(), nxt))
            self.depth -= 1
            return result
        return self.comparison()

    def comparison(self) -> Value:
        start = self.peek()
        left = self.sum()
        parts: list[Formula] = []
        while self.peek().kind == "op" and self.peek().text in ("<=", "<", ">=", ">", "==", "!="):
            op = self.take()
            right_tok = self.peek()
            right = self.sum()
            parts.append(self.compare(left, op, right, start, right_tok))
            left, start = right, right_tok
        if not parts:
            return left
        return parts[0] if len(parts) == 1 else And(tuple(parts))

    def sum(self) -> Value:
        start = self.peek()
        left = self.product()
        while self.peek().kind == "op" and self.peek().text in ("+", "-"):
            op = self.take()
            tok = self.peek()
            right = self.arith(self.product(), tok)
            lin = self.arith(left, start)
            left = _Num(lin.add(right if op.text == "+" else right.scale(Fraction(-1))))
        return left

    def product(self) -> Value:
        start = self.peek()
        left = self.unary()
        while self.peek().kind == "op" and self.peek().text in ("*", "/"):
            op = self.take()
            tok = self.peek()
            right = self.arith(self.unary(), tok)
            lin = self.arith(left, start)
            if op.text == "*":
                if lin.terms and right.terms:
                    self.fail(op.col, "non-linear: a product of two non-constant terms")
                left = _Num(right.scale(lin.const) if not lin.terms else lin.scale(right.const))
            else:
                if right.terms:
                    self.fail(tok.col, "non-linear: division by a non-constant")
                if right.const == 0:
                    self.fail(tok.col, "division by zero")
                left = _Num(lin.scale(1 / right.const))
        return left

    def unary(self) -> Value:
        tok = self.peek()
        if tok.kind == "op" and tok.text in ("-", "+"):
            self.take()
            self.nest(tok)
            nxt = self.peek()
            lin = self.arith(self.unary(), nxt)
            self.depth -= 1
            return _Num(lin.scale(Fraction(-1 if tok.text == "-" else 1)))
        return self.atom()

    def atom(self) -> Value:
        tok = self.take()
        if tok.kind == "number":
            return _Num(Linear.constant(self.number(tok)))
        if tok.kind == "string":
            return _Num(string=tok.text[1:-1])
        if tok.kind == "op" and tok.text == "(":
            self.nest(tok)
            inner = self.formula()
            self.expect(")", tok)
            self.depth -= 1
            return inner
        if tok.kind == "quoted":
            return self.variable(tok.text[1:-1], tok)
        if tok.kind == "name":
            if tok.text in ("true", "false"):
                return Const(tok.text == "true")
            if tok.text == "prob":
                return self.prob(tok)
            if tok.text == "action":
                if self.policy.actions is None:
                    self.fail(
                        tok.col,
                        "'action' is for discrete policies; this one has "
                        f"outputs {', '.join(self.policy.output_names)}",
                    )
                self.need("p", tok, "the action")
                return _Num(action=True)
            if self.peek().text == "(" and self.peek().kind == "op":
                self.fail(
                    tok.col,
                    f'calls are not allowed ({tok.text!r}); the only function is prob("action")',
                )
            if tok.text in ("and", "or", "not"):
                self.fail(tok.col, f"{tok.text!r} needs an operand before it")
            return self.variable(tok.text, tok)
        found = "the end" if tok.kind == "end" else repr(tok.text)
        self.fail(tok.col, f"expected a number, a name or '(', found {found}")
        raise AssertionError  # unreachable: fail raises

    def number(self, tok: _Token) -> Fraction:
        """The exact value of a decimal, refusing exponents that need a gigantic integer."""
        mantissa, _, exponent = tok.text.lower().partition("e")
        if len(mantissa) > MAX_DIGITS or (exponent and abs(int(exponent)) > MAX_EXPONENT):
            self.fail(
                tok.col,
                f"number {tok.text[:20]!r} is out of range (at most "
                f"{MAX_DIGITS} digits, exponents within ±{MAX_EXPONENT})",
            )
        return Fraction(tok.text)

    def prob(self, tok: _Token) -> _Num:
        if self.policy.actions is None:
            self.fail(tok.col, "prob() is for discrete policies")
        self.need("p", tok, "prob()")
        self.expect("(", tok)
        arg = self.take()
        if arg.kind != "string":
            self.fail(arg.col, 'prob() takes an action name in quotes, e.g. prob("brake")')
        self.expect(")", tok)
        return _Num(Linear.var(("p", self.action_index(arg.text[1:-1], arg))))

    def action_index(self, name: str, tok: _Token) -> int:
        actions = self.policy.actions or ()
        if name not in actions:
            self.fail(
                tok.col,
                f"unknown action {name!r}{_suggest(name, actions)}; actions: {', '.join(actions)}",
            )
        return actions.index(name)

    def variable(self, name: str, tok: _Token) -> _Num:
        var = self.names.get(name)
        if var is None:
            known = [n for n, v in self.names.items() if v[0] in self.allow]
            self.fail(
                tok.col,
                f"unknown name {name!r}{_suggest(name, known)}; "
                f"known: {', '.join(known) or 'none'}",
            )
        assert var is not None
        self.need(var[0], tok, f"{name!r}")
        return _Num(Linear.var(var))

    def need(self, kind: VarKind, tok: _Token, what: str) -> None:
        if kind not in self.allow:
            where = {"x": "inputs", "y": "outputs", "p": "the action"}
            self.fail(
                tok.col, f"{what} cannot appear here: an assumption may only mention {where['x']}"
            )

    # type checks
    def arith(self, v: Value, tok: _Token) -> Linear:
        if isinstance(v, _Num) and v.lin is not None:
            return v.lin
        what = (
            "'action'"
            if isinstance(v, _Num) and v.action
            else "a string"
            if isinstance(v, _Num)
            else "a condition"
        )
        self.fail(tok.col, f"expected a number here, found {what}")
        raise AssertionError

    def as_formula(self, v: Value, tok: _Token) -> Formula:
        if isinstance(v, _Num):
            what = (
                "'action' (compare it: action == \"name\")"
                if v.action
                else "a string"
                if v.string is not None
                else "a number"
            )
            self.fail(tok.col, f"expected a condition, found {what}")
        return v

    def compare(self, left: Value, op: _Token, right: Value, ltok: _Token, rtok: _Token) -> Formula:
        lact = isinstance(left, _Num) and (left.action or left.string is not None)
        ract = isinstance(right, _Num) and (right.action or right.string is not None)
        if lact or ract:
            return self.compare_action(left, op, right, ltok, rtok)
        a, b = self.arith(left, ltok), self.arith(right, rtok)
        diff = a.add(b.scale(Fraction(-1)))  # a - b
        if op.text == "!=":
            self.fail(
                op.col, "'!=' compares an action with a name; for numbers write a < b or a > b"
            )
        if op.text in (">=", ">"):
            return Compare(diff.scale(Fraction(-1)), "<=" if op.text == ">=" else "<")
        return Compare(diff, op.text)  # type: ignore[arg-type]  # "<=", "<" or "==" by now

    def compare_action(
        self, left: Value, op: _Token, right: Value, ltok: _Token, rtok: _Token
    ) -> Formula:
        sides = [(left, ltok), (right, rtok)]
        acts = [t for v, t in sides if isinstance(v, _Num) and v.action]
        strings = [(v.string, t) for v, t in sides if isinstance(v, _Num) and v.string is not None]
        if len(acts) != 1 or len(strings) != 1:
            self.fail(ltok.col, 'compare the action with a name in quotes: action == "name"')
        if op.text not in ("==", "!="):
            self.fail(op.col, f"actions compare with == or !=, not {op.text!r}")
        name, tok = strings[0]
        return ActionIs(self.action_index(name or "", tok), op.text == "==")


def _suggest(name: str, known: Iterator[str] | list[str] | tuple[str, ...]) -> str:
    close = difflib.get_close_matches(name, list(known), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def parse(
    policy: Policy,
    text: str,
    *,
    where: str = "expression",
    allow: set[VarKind] | frozenset[VarKind] = frozenset({"x", "y", "p"}),
) -> Formula:
    """Parse ``text`` against ``policy``'s names; ``allow`` restricts which kinds of
    variable may appear (an assumption: inputs only). PropertyError on anything else."""
    if not isinstance(text, str):
        raise PropertyError(f"{where}: expected a string, got {type(text).__name__}")
    return _Parser(policy, text, where, set(allow)).parse()


def holds(f: Formula, env: Mapping[Var, Fraction], action: int | None = None) -> bool:
    """Exact truth of ``f`` for the given variable values (inputs, outputs, probabilities
    as Fractions; NaN outputs must be given as None-free envs: see verify.check)."""
    if isinstance(f, Const):
        return f.value
    if isinstance(f, Compare):
        v = f.lin.value(env)
        return v <= 0 if f.op == "<=" else v < 0 if f.op == "<" else v == 0
    if isinstance(f, ActionIs):
        return (action == f.action) == f.positive
    if isinstance(f, Not):
        return not holds(f.arg, env, action)
    if isinstance(f, And):
        return all(holds(a, env, action) for a in f.args)
    return any(holds(a, env, action) for a in f.args)


def variables(f: Formula) -> set[Var]:
    """Every variable ``f`` mentions."""
    if isinstance(f, Compare):
        return {v for v, _ in f.lin.terms}
    if isinstance(f, Not):
        return variables(f.arg)
    if isinstance(f, And | Or):
        return set().union(*(variables(a) for a in f.args))
    return set()


def mentions_action(f: Formula) -> bool:
    if isinstance(f, ActionIs):
        return True
    if isinstance(f, Not):
        return mentions_action(f.arg)
    if isinstance(f, And | Or):
        return any(mentions_action(a) for a in f.args)
    return False


def nnf(f: Formula, negate: bool = False) -> Formula:
    """``f`` (or ``not f``) with every negation pushed into the atoms, exactly:
    not (e <= 0) is -e < 0, not (e < 0) is -e <= 0, not (e == 0) is e < 0 or -e < 0."""
    if isinstance(f, Const):
        return Const(f.value != negate)
    if isinstance(f, ActionIs):
        return ActionIs(f.action, f.positive != negate)
    if isinstance(f, Not):
        return nnf(f.arg, not negate)
    if isinstance(f, And | Or):
        args = tuple(nnf(a, negate) for a in f.args)
        return (Or if isinstance(f, And) == negate else And)(args)
    if not negate:
        return f
    neg = f.lin.scale(Fraction(-1))
    if f.op == "<=":
        return Compare(neg, "<")
    if f.op == "<":
        return Compare(neg, "<=")
    return Or((Compare(f.lin, "<"), Compare(neg, "<")))
