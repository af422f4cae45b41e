"""The property expression parser (verify.expressions): fuzzed, checked against expressions
generated here with known exact coefficients and truth values, and every rejection checked
for the column of the offending text."""

from __future__ import annotations

import builtins
import re
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from fractions import Fraction
from pathlib import Path
from typing import Any
from unittest import mock

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from icct.ir import CategoricalLeaf, ConstantLeaf, Input, Output, Policy, Transform
from tests.support.property_helpers import (
    Act,
    All,
    Bool,
    Chain,
    Cmp,
    Lin,
    Neg,
    Some,
    Spec,
    dec,
    name_text,
    prob_key,
    render,
    truth,
)
from verify import PropertyError, parse
from verify.expressions import (
    ActionIs,
    And,
    Compare,
    Const,
    Linear,
    Not,
    Or,
    holds,
    nnf,
)

CONT = Policy(
    "cont",
    [
        Input("speed", "m/s", 0.0, 40.0),
        Input("gap", "m", 0.0, 100.0),
        Input("lane offset", "m", -2.0, 2.0),
        Input("and", "", 0.0, 1.0),
        Input("x_1"),
    ],
    [Output("accel"), Output("steer", transform=Transform("tanh_affine", -1.0, 1.0))],
    [ConstantLeaf([0.0, 0.0])],
)
DISC = Policy(
    "disc",
    [Input("speed", "m/s", 0.0, 40.0), Input("gap", "m", 0.0, 100.0)],
    [],
    [CategoricalLeaf([0.5, 0.25, 0.25])],
    actions=["brake", "keep", "go left"],
)
CONT_NAMES = ["speed", "gap", "lane offset", "and", "x_1", "accel", "steer"]
DISC_NAMES = ["speed", "gap", prob_key("brake"), prob_key("keep"), prob_key("go left")]
FAST = settings(max_examples=300, deadline=None)


def var_of(policy: Policy, name: str) -> tuple[str, int]:
    """The parser's variable for a name, by the documented convention (x: input, y: output,
    p: action probability), worked out here from the policy."""
    if name.startswith("prob("):
        return ("p", list(policy.actions or ()).index(name[6:-2]))
    if name in policy.input_names:
        return ("x", policy.input_names.index(name))
    return ("y", policy.output_names.index(name))


def env_vars(policy: Policy, env: dict[str, Fraction]) -> dict[tuple[str, int], Fraction]:
    return {var_of(policy, k): v for k, v in env.items()}  # type: ignore[misc]


def column(err: PropertyError) -> int:
    m = re.search(r"at column (\d+) of ", str(err))
    assert m, f"no column in {err}"
    return int(m.group(1))


@contextmanager
def nothing_evaluated() -> Iterator[list[str]]:
    """eval/exec/compile/open raise (and are recorded) while inside."""
    calls: list[str] = []

    def trap(name: str) -> Any:
        def f(*args: object, **kwargs: object) -> None:
            calls.append(name)
            raise AssertionError(f"the parser called {name}")

        return f

    with mock.patch.multiple(
        builtins, eval=trap("eval"), exec=trap("exec"), compile=trap("compile"), open=trap("open")
    ):
        yield calls


def assert_well_formed(f: object, policy: Policy, allow: set[str]) -> None:
    """A Formula of the documented node types, with exact, sorted, non-zero terms on
    variables of the allowed kinds and existing indices."""
    sizes = {"x": len(policy.inputs), "y": len(policy.outputs), "p": len(policy.actions or ())}
    if isinstance(f, Compare):
        assert f.op in ("<=", "<", "==")
        assert isinstance(f.lin, Linear) and isinstance(f.lin.const, Fraction)
        keys = [v for v, _ in f.lin.terms]
        assert keys == sorted(set(keys))
        for (kind, idx), c in f.lin.terms:
            assert kind in allow and 0 <= idx < sizes[kind]
            assert isinstance(c, Fraction) and c != 0
    elif isinstance(f, ActionIs):
        assert policy.actions is not None and "p" in allow
        assert 0 <= f.action < len(policy.actions) and isinstance(f.positive, bool)
    elif isinstance(f, Const):
        assert isinstance(f.value, bool)
    elif isinstance(f, Not):
        assert_well_formed(f.arg, policy, allow)
    else:
        assert isinstance(f, And | Or) and len(f.args) >= 2, f
        for a in f.args:
            assert_well_formed(a, policy, allow)


# ---------------------------------------------------------------------------- fuzz

TOKENS = [
    "and",
    "or",
    "not",
    "(",
    ")",
    "<=",
    "<",
    ">=",
    ">",
    "==",
    "!=",
    "+",
    "-",
    "*",
    "/",
    "0",
    "1.5",
    "1e3",
    ".5",
    "7.",
    "speed",
    "gap",
    "`lane offset`",
    "`and`",
    "accel",
    "steer",
    "x_1",
    "prob",
    "action",
    '"brake"',
    "'keep'",
    '"go left"',
    "true",
    "false",
    'prob("brake")',
    "`steer`",
]
JUNK = [
    "__import__",
    "os",
    ".",
    "[",
    "]",
    "=",
    "**",
    "lambda",
    ":",
    "\\",
    "{",
    "}",
    "#",
    "@",
    "$",
    ";",
    ",",
    "``",
    '"',
    "'",
    "`",
    "open",
    "eval",
    "x.y",
    "\n",
    "\t",
    "é",
    "𝔁",
    "0x10",
    "1_0",
    "∞",
    "nan",
    "inf",
    "1e99",
    "0.0000",
    "\x00",
    "\u200b",
    "exec(",
    "import",
    "system",
    "__class__",
    "%",
    "^",
    "~",
    "!",
    "&",
    "|",
    "?",
    "is",
    "in",
    "if",
    "else",
]
POLICIES = st.sampled_from([(CONT, {"x", "y"}), (CONT, {"x"}), (DISC, {"x", "p"}), (DISC, {"x"})])


def parse_or_error(policy: Policy, text: str, allow: set[str]) -> object:
    with nothing_evaluated() as calls:
        try:
            f = parse(policy, text, allow=allow)  # type: ignore[arg-type]
        except PropertyError as exc:
            f = exc
    assert calls == []
    if isinstance(f, PropertyError):
        assert str(f).startswith("expression: ")
        col = column(f)
        assert 1 <= col <= len(text) + 1
    else:
        assert_well_formed(f, policy, allow)
    return f


@FAST
@given(POLICIES, st.text(max_size=60))
def test_fuzz_random_text(case: tuple[Policy, set[str]], text: str) -> None:
    parse_or_error(case[0], text, case[1])


@FAST
@given(
    POLICIES,
    st.lists(st.sampled_from(TOKENS) | st.sampled_from(JUNK), max_size=14),
    st.sampled_from([" ", "", "  "]),
)
def test_fuzz_token_sequences(case: tuple[Policy, set[str]], tokens: list[str], sep: str) -> None:
    parse_or_error(case[0], sep.join(tokens), case[1])


@FAST
@given(POLICIES, st.lists(st.sampled_from(TOKENS), min_size=1, max_size=14))
def test_fuzz_grammar_tokens_only(case: tuple[Policy, set[str]], tokens: list[str]) -> None:
    parse_or_error(case[0], " ".join(tokens), case[1])


@FAST
@given(st.sampled_from([(CONT, {"x", "y"}), (DISC, {"x", "p"}), (DISC, {"x"})]), st.data())
def test_fuzz_mutated_well_formed_formulas(
    case: tuple[Policy, set[str]], data: st.DataObject
) -> None:
    """Well-formed formulas with one to three tokens deleted, duplicated, swapped or
    replaced (by grammar tokens or junk): deep into the grammar, still only a Formula or a
    PropertyError."""
    policy, allow = case
    names = CONT_NAMES if policy is CONT else DISC_NAMES
    spec = data.draw(formulas(names, list(policy.actions or ())))
    tokens = render(spec, data.draw(st.booleans())).replace("(", "( ").replace(")", " )").split(" ")
    for _ in range(data.draw(st.integers(1, 3))):
        k = data.draw(st.integers(0, len(tokens) - 1))
        how = data.draw(st.sampled_from(["delete", "dup", "swap", "insert", "replace"]))
        other = data.draw(st.sampled_from(TOKENS) | st.sampled_from(JUNK))
        if how == "delete" and len(tokens) > 1:
            del tokens[k]
        elif how == "dup":
            tokens.insert(k, tokens[k])
        elif how == "swap":
            j = data.draw(st.integers(0, len(tokens) - 1))
            tokens[k], tokens[j] = tokens[j], tokens[k]
        elif how == "insert":
            tokens.insert(k, other)
        else:
            tokens[k] = other
    parse_or_error(policy, " ".join(tokens), allow)


@pytest.mark.parametrize(
    ("text", "same_as"),
    [
        ("(" * 200 + "speed <= 1" + ")" * 200, "speed <= 1"),
        ("speed <= " + "(" * 200 + "1" + ")" * 200, "speed <= 1"),
        ("not " * 1200 + "speed <= 1", "speed <= 1"),
        ("-" * 1200 + "1 <= speed", "1 <= speed"),
        ("+" * 1200 + "1 <= speed", "1 <= speed"),
    ],
    ids=["parens", "arithmetic parens", "not", "minus", "plus"],
)
def test_deep_nesting_gives_a_formula_or_a_property_error(text: str, same_as: str) -> None:
    """Nesting is not limited by the grammar: a deep expression must still give a Formula
    (or a PropertyError saying it is too deep), never a RecursionError."""
    try:
        f = parse(CONT, text)
    except PropertyError:
        return
    assert f == parse(CONT, same_as)


def test_huge_exponents_give_a_result_or_an_error_promptly() -> None:
    """``1e999999999`` is a valid number token; reading it must not build a billion-digit
    integer (which takes hours and gigabytes): a Formula or a PropertyError, in seconds.
    Run in a child process with a memory cap and a time limit."""
    code = (
        "import resource\n"
        "resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))\n"
        "from tests.verify.test_verify_expressions import CONT\n"
        "from verify import PropertyError, parse\n"
        "for text in ('speed <= 1e999999999', 'speed <= 1e-999999999', 'speed <= 5e300'):\n"
        "    try:\n"
        "        parse(CONT, text)\n"
        "    except PropertyError:\n"
        "        pass\n"
        "print('done')\n"
    )
    root = Path(__file__).resolve().parents[2]
    try:
        run = subprocess.run(
            [sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=10
        )
    except subprocess.TimeoutExpired:
        pytest.fail("parse('speed <= 1e999999999') did not finish in 10 s")
    assert run.returncode == 0 and run.stdout.strip() == "done", run.stderr[-2000:]


# ---------------------------------------------------------------------------- arithmetic

DECIMALS = st.builds(lambda n, k: Fraction(n, 10**k), st.integers(-3000, 3000), st.integers(0, 3))


def number_text(q: Fraction, draw: st.DrawFn) -> str:
    """q >= 0 in one of several exact spellings."""
    assert q >= 0
    base = dec(q)
    forms = [base]
    if "." in base:
        forms += [base + "0", f"{dec(q * 10)}e-1"]
        if base.startswith("0."):
            forms.append(base[1:])
    else:
        forms += [base + ".", base + ".0", f"{dec(q / 100)}E2", f"{base}e0"]
    return draw(st.sampled_from(forms))


@st.composite
def arith(draw: st.DrawFn, names: list[str], depth: int = 0) -> tuple[str, int, Any]:
    """(text, precedence level, tree) of a random linear expression; levels:
    1 sum, 2 product, 3 unary, 4 atom. Trees: ('num', q), ('var', name), ('neg', t),
    ('add'|'sub', a, b), ('mul', q, t), ('div', t, q)."""
    kinds = ["num", "var"] + (
        ["neg", "add", "sub", "mul", "mulr", "div", "paren"] if depth < 4 else []
    )
    kind = draw(st.sampled_from(kinds))
    if kind == "num":
        q = abs(draw(DECIMALS))
        return number_text(q, draw), 4, ("num", q)
    if kind == "var":
        name = draw(st.sampled_from(names))
        return (name if name.startswith("prob(") else name_text(name)), 4, ("var", name)

    def sub(min_level: int) -> tuple[str, Any]:
        text, level, tree = draw(arith(names, depth + 1))
        return (f"({text})" if level < min_level else text), tree

    if kind == "paren":
        text, tree = sub(5)
        return text, 4, tree
    if kind == "neg":
        text, tree = sub(3)
        return f"-{text}", 3, ("neg", tree)
    if kind in ("add", "sub"):
        a, ta = sub(1)
        b, tb = sub(2)
        return f"{a} {'+' if kind == 'add' else '-'} {b}", 1, (kind, ta, tb)
    q = draw(DECIMALS)
    qt = ("-" if q < 0 else "") + number_text(abs(q), draw)
    if kind == "mul":
        b, tb = sub(3)
        return f"{qt} * {b}", 2, ("mul", q, tb)
    a, ta = sub(2)
    if kind == "mulr":
        return f"{a} * {qt}", 2, ("mul", q, ta)
    if q == 0:
        q, qt = Fraction(1, 4), "0.25"
    return f"{a} / {qt}", 2, ("div", ta, q)


def coefficients(tree: Any) -> tuple[dict[str, Fraction], Fraction]:
    """The exact linear form of a generated tree: (name -> coefficient, constant)."""
    kind = tree[0]
    if kind == "num":
        return {}, tree[1]
    if kind == "var":
        return {tree[1]: Fraction(1)}, Fraction(0)
    if kind == "neg":
        c, k = coefficients(tree[1])
        return {n: -v for n, v in c.items()}, -k
    if kind in ("add", "sub"):
        (ca, ka), (cb, kb) = coefficients(tree[1]), coefficients(tree[2])
        s = 1 if kind == "add" else -1
        out = dict(ca)
        for n, v in cb.items():
            out[n] = out.get(n, Fraction(0)) + s * v
        return out, ka + s * kb
    if kind == "mul":
        c, k = coefficients(tree[2])
        return {n: tree[1] * v for n, v in c.items()}, tree[1] * k
    c, k = coefficients(tree[1])
    return {n: v / tree[2] for n, v in c.items()}, k / tree[2]


def value(tree: Any, env: dict[str, Fraction]) -> Fraction:
    """The tree evaluated directly (not through its linear form)."""
    kind = tree[0]
    if kind == "num":
        return tree[1]
    if kind == "var":
        return env[tree[1]]
    if kind == "neg":
        return -value(tree[1], env)
    if kind == "add":
        return value(tree[1], env) + value(tree[2], env)
    if kind == "sub":
        return value(tree[1], env) - value(tree[2], env)
    if kind == "mul":
        return tree[1] * value(tree[2], env)
    return value(tree[1], env) / tree[2]


def expected_linear(policy: Policy, coefs: dict[str, Fraction], const: Fraction) -> Linear:
    terms = sorted((var_of(policy, n), c) for n, c in coefs.items() if c != 0)
    return Linear(tuple(terms), const)  # type: ignore[arg-type]


ENV_VALUES = st.one_of(DECIMALS, st.floats(-1e3, 1e3, allow_nan=False).map(Fraction))


@settings(max_examples=300, deadline=None)
@given(st.sampled_from([(CONT, CONT_NAMES), (DISC, DISC_NAMES)]), st.data())
def test_linear_expressions_parse_to_their_exact_form(
    case: tuple[Policy, list[str]], data: st.DataObject
) -> None:
    policy, names = case
    left, _, lt = data.draw(arith(names))
    right, _, rt = data.draw(arith(names))
    op = data.draw(st.sampled_from(["<=", "<", ">=", ">", "=="]))
    space = data.draw(st.sampled_from([" ", "", "\t", "\n  "]))
    text = f"{left}{space}{op}{space}{right}"
    f = parse(policy, text)
    (cl, kl), (cr, kr) = coefficients(lt), coefficients(rt)
    diff = dict(cl)
    for n, v in cr.items():
        diff[n] = diff.get(n, Fraction(0)) - v
    # a op b is stored as (a - b) op 0, and a >= b as (b - a) <= 0
    if op in (">=", ">"):
        want = Compare(
            expected_linear(policy, {n: -v for n, v in diff.items()}, kr - kl),
            "<=" if op == ">=" else "<",
        )
    else:
        want = Compare(expected_linear(policy, diff, kl - kr), op)  # type: ignore[arg-type]
    assert f == want, text
    for _ in range(5):
        env = {n: data.draw(ENV_VALUES) for n in names}
        a, b = value(lt, env), value(rt, env)
        expected = {"<=": a <= b, "<": a < b, ">=": a >= b, ">": a > b, "==": a == b}[op]
        assert holds(f, env_vars(policy, env)) == expected, (text, env)
    # at the boundary: solve for one variable so that both sides are equal
    diff = {n: c for n, c in diff.items() if c != 0}
    if diff:
        n0, c0 = next(iter(diff.items()))
        env = {n: data.draw(DECIMALS) for n in names}
        rest = sum((c * env[n] for n, c in diff.items() if n != n0), Fraction(0)) + kl - kr
        env[n0] = -rest / c0
        assert value(lt, env) == value(rt, env)
        assert holds(f, env_vars(policy, env)) == (op in ("<=", ">=", "=="))


def test_exact_decimals() -> None:
    f = parse(CONT, "speed <= 0.1")
    assert f == Compare(Linear(((("x", 0), Fraction(1)),), Fraction(-1, 10)), "<=")
    f = parse(CONT, "2.5E2 * gap - 1e-3 >= .5 + 7.")
    # (0.5 + 7) - (250·gap - 0.001) <= 0
    assert f == Compare(
        Linear(((("x", 1), Fraction(-250)),), Fraction(15, 2) + Fraction(1, 1000)), "<="
    )
    assert parse(CONT, "speed / 3 <= 1") == Compare(
        Linear(((("x", 0), Fraction(1, 3)),), Fraction(-1)), "<="
    )
    # products with a constant on either side, and a cancellation that removes the term
    assert parse(CONT, "(speed + 1) * 2 - 2 * speed <= 3") == Compare(
        Linear((), Fraction(-1)), "<="
    )
    assert parse(CONT, "0 * speed + accel <= 0") == Compare(
        Linear(((("y", 0), Fraction(1)),), Fraction(0)), "<="
    )


# ---------------------------------------------------------------------------- formulas


@st.composite
def lins(draw: st.DrawFn, names: list[str]) -> Lin:
    chosen = draw(st.lists(st.sampled_from(names), max_size=2, unique=True))
    return Lin(tuple((n, draw(DECIMALS.filter(lambda q: q != 0))) for n in chosen), draw(DECIMALS))


@st.composite
def formulas(draw: st.DrawFn, names: list[str], actions: list[str], depth: int = 0) -> Spec:
    kinds = (
        ["cmp", "chain", "bool"]
        + (["act"] if actions else [])
        + (["not", "and", "or"] if depth < 3 else [])
    )
    kind = draw(st.sampled_from(kinds))
    if kind == "cmp":
        return Cmp(
            draw(lins(names)),
            draw(st.sampled_from(["<=", "<", ">=", ">", "=="])),
            draw(lins(names)),
        )
    if kind == "chain":
        k = draw(st.integers(3, 4))
        return Chain(
            tuple(draw(lins(names)) for _ in range(k)),
            tuple(draw(st.sampled_from(["<=", "<", ">=", ">", "=="])) for _ in range(k - 1)),
        )
    if kind == "bool":
        return Bool(draw(st.booleans()))
    if kind == "act":
        return Act(draw(st.sampled_from(actions)), draw(st.booleans()))
    if kind == "not":
        return Neg(draw(formulas(names, actions, depth + 1)))
    args = tuple(draw(st.lists(formulas(names, actions, depth + 1), min_size=2, max_size=3)))
    return All(args) if kind == "and" else Some(args)


def spec_constants(f: Spec) -> list[Fraction]:
    if isinstance(f, Cmp):
        return [f.lhs.const, f.rhs.const]
    if isinstance(f, Chain):
        return [it.const for it in f.items]
    if isinstance(f, Neg):
        return spec_constants(f.arg)
    if isinstance(f, All | Some):
        return [c for a in f.args for c in spec_constants(a)]
    return []


def no_not(f: object) -> bool:
    if isinstance(f, Not):
        return False
    if isinstance(f, And | Or):
        return all(no_not(a) for a in f.args)
    return True


@settings(max_examples=250, deadline=None)
@given(
    st.sampled_from([(CONT, CONT_NAMES, []), (DISC, DISC_NAMES, list(DISC.actions or ()))]),
    st.booleans(),
    st.data(),
)
def test_formulas_hold_exactly_when_the_generated_expression_does(
    case: Any, parens: bool, data: st.DataObject
) -> None:
    """Random and/or/not/chains (rendered with only the parentheses precedence needs, or
    with all of them): holds() agrees with the generated formula, and nnf() keeps the
    meaning (and its negation negates it) with no Not left."""
    policy, names, actions = case
    spec = data.draw(formulas(names, actions))
    text = render(spec, parens)
    f = parse(policy, text)
    assert_well_formed(f, policy, {"x", "y", "p"})
    pos, neg = nnf(f), nnf(f, True)
    assert no_not(pos) and no_not(neg)
    values = [*spec_constants(spec), Fraction(0)]
    for _ in range(6):
        env = {n: data.draw(st.sampled_from(values) | ENV_VALUES) for n in names}
        action = data.draw(st.sampled_from(actions)) if actions else None
        index = actions.index(action) if action is not None else None
        expected = truth(spec, env, action)
        ev = env_vars(policy, env)
        assert holds(f, ev, index) == expected, (text, env, action)
        assert holds(pos, ev, index) == expected
        assert holds(neg, ev, index) == (not expected)


BOOLS = [False, True]
A, B, C = "speed <= 1", "gap <= 1", "accel <= 1"


def env_for(a: bool, b: bool, c: bool) -> dict[tuple[str, int], Fraction]:
    return {
        ("x", 0): Fraction(0 if a else 2),
        ("x", 1): Fraction(1 if b else 3),
        ("y", 0): Fraction(1 if c else 5),
        ("x", 2): Fraction(0),
        ("x", 3): Fraction(0),
        ("x", 4): Fraction(0),
        ("y", 1): Fraction(0),
    }


@pytest.mark.parametrize(
    ("text", "meaning"),
    [
        (f"not {A} and {B} or {C}", lambda a, b, c: ((not a) and b) or c),
        (f"{A} or {B} and {C}", lambda a, b, c: a or (b and c)),
        (f"not {A} or {B}", lambda a, b, c: (not a) or b),
        (f"not ({A} or {B})", lambda a, b, c: not (a or b)),
        (f"not not {A}", lambda a, b, c: a),
        (f"{A} and not {B} or not {C} and {A}", lambda a, b, c: (a and not b) or (not c and a)),
        (f"({A} or {B}) and {C}", lambda a, b, c: (a or b) and c),
        (f"{A} or not {B} and {C} or {B}", lambda a, b, c: a or ((not b) and c) or b),
        (f"true and {A} or false", lambda a, b, c: a),
        (f"{A} and ({B} or {C}) and not false", lambda a, b, c: a and (b or c)),
    ],
)
def test_precedence_not_over_and_over_or(text: str, meaning: Any) -> None:
    f = parse(CONT, text)
    for a in BOOLS:
        for b in BOOLS:
            for c in BOOLS:
                assert holds(f, env_for(a, b, c)) == meaning(a, b, c), (text, a, b, c)


def test_comparison_binds_tighter_than_not_and_arithmetic_tighter_than_comparison() -> None:
    f = parse(CONT, "not speed + 1 <= 2 * gap")
    assert f == Not(
        Compare(Linear(((("x", 0), Fraction(1)), (("x", 1), Fraction(-2))), Fraction(1)), "<=")
    )


@pytest.mark.parametrize(
    ("text", "parts"),
    [
        ("0 <= speed <= 1", [("0", "<=", "speed"), ("speed", "<=", "1")]),
        ("0 < speed < gap <= 5", [("0", "<", "speed"), ("speed", "<", "gap"), ("gap", "<=", "5")]),
        ("1 >= speed > -1", [("1", ">=", "speed"), ("speed", ">", "-1")]),
        ("speed == gap == 2", [("speed", "==", "gap"), ("gap", "==", "2")]),
        ("-1 <= speed - gap <= 1", [("-1", "<=", "speed - gap"), ("speed - gap", "<=", "1")]),
    ],
)
def test_chains_are_conjunctions_of_neighbouring_comparisons(text: str, parts: list) -> None:
    f = parse(CONT, text)
    assert isinstance(f, And) and len(f.args) == len(parts)
    for got, (a, op, b) in zip(f.args, parts, strict=True):
        assert got == parse(CONT, f"{a} {op} {b}")
    # and on the boundaries
    grid = [Fraction(v, 2) for v in range(-4, 12)]
    for s in grid:
        for g in grid:
            env = {("x", 0): s, ("x", 1): g}
            want = all(holds(parse(CONT, f"{a} {op} {b}"), env) for a, op, b in parts)
            assert holds(f, env) == want


# ---------------------------------------------------------------------------- names


def test_quoted_names_keywords_and_discrete_atoms() -> None:
    assert parse(CONT, "`lane offset` + 2 * `and` >= x_1") == Compare(
        Linear(
            ((("x", 2), Fraction(-1)), (("x", 3), Fraction(-2)), (("x", 4), Fraction(1))),
            Fraction(0),
        ),
        "<=",
    )
    assert parse(CONT, "`speed` <= 1") == parse(CONT, "speed <= 1")
    assert parse(CONT, "steer <= 0.5 or accel >= 1") == Or(
        (
            Compare(Linear(((("y", 1), Fraction(1)),), Fraction(-1, 2)), "<="),
            Compare(Linear(((("y", 0), Fraction(-1)),), Fraction(1)), "<="),
        )
    )
    assert parse(DISC, 'action == "go left"') == ActionIs(2, True)
    assert parse(DISC, "action != 'keep'") == ActionIs(1, False)
    assert parse(DISC, '"brake" == action') == ActionIs(0, True)
    assert parse(DISC, 'prob("go left") >= 0.5') == Compare(
        Linear(((("p", 2), Fraction(-1)),), Fraction(1, 2)), "<="
    )
    assert parse(DISC, 'action == "brake" or action == "keep"') == Or((ActionIs(0), ActionIs(1)))
    assert parse(DISC, 'not action == "brake"') == Not(ActionIs(0))
    assert parse(DISC, 'speed <= 3 and prob("keep") + prob("brake") < 1') == And(
        (
            Compare(Linear(((("x", 0), Fraction(1)),), Fraction(-3)), "<="),
            Compare(Linear(((("p", 0), Fraction(1)), (("p", 1), Fraction(1))), Fraction(-1)), "<"),
        )
    )
    assert parse(CONT, "true") == Const(True) and parse(CONT, "(false)") == Const(False)


def test_assumptions_may_use_inputs_only() -> None:
    f = parse(CONT, "speed <= 1 and `lane offset` > 0", allow={"x"})
    assert isinstance(f, And)
    assert parse(DISC, "gap >= 2", allow={"x"}) == Compare(
        Linear(((("x", 1), Fraction(-1)),), Fraction(2)), "<="
    )


# ---------------------------------------------------------------------------- rejections

END = object()
R = [
    # (policy, allow, text, offending text (column inside it) or END, words in the message)
    (CONT, None, '__import__("os")', "__import__", ["__import__", "call"]),
    (CONT, None, 'speed + __import__("os") <= 1', "__import__", ["__import__"]),
    (CONT, None, '__import__("os").system("ls")', ["__import__", "."], []),
    (CONT, None, "speed.real <= 1", ".", ["attribute"]),
    (CONT, None, "x.y", ["x", "."], []),
    (CONT, None, 'open("f")', "open", ["open", "call"]),
    (CONT, None, 'gap >= 0 and open("f") == 1', "open", ["open"]),
    (CONT, None, "eval('1') <= 2", "eval", ["eval"]),
    (CONT, None, "abs(speed) <= 2", "abs", ["abs"]),
    (CONT, None, "speed * gap <= 1", "speed * gap", ["non-linear"]),
    (CONT, None, "2 * speed * accel <= 1", "2 * speed * accel", ["non-linear"]),
    (CONT, None, "(speed + 1) * (gap - 1) <= 1", "(speed + 1) * (gap - 1)", ["non-linear"]),
    (CONT, None, "speed / gap <= 1", "speed / gap", ["non-linear"]),
    (CONT, None, "1 / speed <= 1", "1 / speed", ["non-linear"]),
    (CONT, None, "speed ** 2 <= 1", "**", ["power"]),
    (CONT, None, "speed <= 1/0", "1/0", ["zero"]),
    (CONT, None, "speed <= 1 / (2 - 2)", "1 / (2 - 2)", ["zero"]),
    (CONT, None, "lambda", "lambda", ["lambda"]),
    (CONT, None, "lambda: speed", ["lambda", ":"], []),
    (CONT, None, "[1]", "[", ["index"]),
    (CONT, None, "speed[0] <= 1", "[", []),
    (CONT, None, "speed = 1", "=", ["=="]),
    (CONT, None, "spede <= 1", "spede", ["'spede'", "'speed'"]),
    (CONT, None, "gap >= 0 and spede <= 1", "spede", ["'spede'", "'speed'"]),
    (CONT, None, "speed <= 1 and\n  acel >= 0", "acel", ["'acel'", "'accel'"]),
    (CONT, None, "`lane ofset` <= 1", "`lane ofset`", ["lane ofset", "lane offset"]),
    (CONT, None, "zzz <= 1", "zzz", ["'zzz'"]),
    (CONT, None, 'action == "brake"', "action", ["action", "discrete"]),
    (CONT, None, 'prob("brake") >= 0.5', "prob", ["prob", "discrete"]),
    (CONT, {"x"}, "speed + accel <= 1", "accel", ["accel", "assumption"]),
    (CONT, {"x"}, "steer <= 1 or speed >= 0", "steer", ["steer"]),
    (DISC, {"x"}, 'speed <= 1 and action == "brake"', "action", ["action"]),
    (DISC, {"x"}, 'prob("brake") >= 0.5', "prob", ["prob"]),
    (DISC, None, 'action == "brk"', '"brk"', ["'brk'", "'brake'"]),
    (DISC, None, 'gap <= 1 or action != "go lft"', '"go lft"', ["go lft", "go left"]),
    (DISC, None, 'prob("kep") >= 0.1', '"kep"', ["'kep'", "'keep'"]),
    (DISC, None, "prob(brake) >= 0.1", "brake", ["quotes"]),
    (DISC, None, 'action < "brake"', "<", ["=="]),
    (DISC, None, "action == 1", "action == 1", []),
    (DISC, None, 'speed <= "brake"', 'speed <= "brake"', []),
    (DISC, None, "action", "action", ["condition"]),
    (DISC, None, 'action + 1 == "brake"', "action", []),
    (CONT, None, "speed != 1", "!=", ["!="]),
    (CONT, None, "(speed <= 1", END, ["')'", "column 1"]),
    (CONT, None, "speed <= 1)", ")", []),
    (CONT, None, "speed <= 1 and", END, []),
    (CONT, None, "speed <= 1 and and gap <= 1", "and gap", ["and"]),
    (CONT, None, "not", END, []),
    (CONT, None, "speed", "speed", ["condition"]),
    (CONT, None, "speed + 1", "speed + 1", ["condition"]),
    (CONT, None, "", END, ["empty"]),
    (CONT, None, "   ", END, []),
    (CONT, None, "speed <= 1 + (gap <= 2)", "(gap <= 2)", ["condition"]),
    (CONT, None, "(speed <= 1) + 1 <= 2", "(speed <= 1)", ["condition"]),
    (CONT, None, "speed <= 1 & gap <= 1", "&", ["and"]),
    (CONT, None, "speed <= 1 || gap <= 1", "|", ["or"]),
    (CONT, None, "!(speed <= 1)", "!", ["not"]),
    (CONT, None, "speed <= 1e", "1e", ["'e'"]),
    (CONT, None, "speed <= 1.5.3", "1.5.3", []),
    (CONT, None, "speed <= 0x10", "x10", ["x10"]),
    (CONT, None, "speed <= 1 # comment", "#", []),
    (CONT, None, "speed <= '1'", "speed <= '1'", []),
    (CONT, None, "speed <= 1 if gap else 2", "if", ["'if'"]),
    (CONT, None, "speed in [1, 2]", ["in", "["], []),
    (CONT, None, "speed <= 1; gap", ";", []),
    (CONT, None, 'speed <= "\\x41"', '"\\x41"', []),
    (CONT, None, "speed <= 1 and `steer", "`", []),
]


@pytest.mark.parametrize(
    ("policy", "allow", "text", "where", "words"), R, ids=[repr(r[2])[:40] for r in R]
)
def test_rejections_point_at_the_offending_text(
    policy: Policy, allow: set[str] | None, text: str, where: object, words: list[str]
) -> None:
    with nothing_evaluated(), pytest.raises(PropertyError) as info:
        parse(
            policy,
            text,
            where="prop 'p' guarantee",
            **({"allow": allow} if allow is not None else {}),
        )
    message = str(info.value)
    assert message.startswith("prop 'p' guarantee: ")
    assert repr(text) in message  # the text is quoted
    col = column(info.value)
    if where is END:
        assert col == len(text) + 1 or not text.strip(), message
    else:
        spans = []
        for piece in [where] if isinstance(where, str) else where:  # type: ignore[union-attr]
            start = text.index(piece)
            spans.append(range(start + 1, start + len(piece) + 1))
        assert any(col in s for s in spans), f"column {col} is not at {where!r}: {message}"
    for word in words:
        assert word.lower() in message.lower(), message


def test_unknown_name_message_lists_the_known_names() -> None:
    with pytest.raises(PropertyError) as info:
        parse(CONT, "sped <= 1")
    message = str(info.value)
    for name in CONT.input_names + CONT.output_names:
        assert name in message


def test_non_strings_are_rejected() -> None:
    for bad in (1, None, 1.5, ["speed <= 1"], b"speed <= 1"):
        with pytest.raises(PropertyError, match="string"):
            parse(CONT, bad)  # type: ignore[arg-type]


def test_nothing_is_evaluated_even_for_code_that_would_have_effects(tmp_path: Any) -> None:
    marker = tmp_path / "pwned"
    texts = [
        f"__import__('os').system('touch {marker}')",
        f"open('{marker}', 'w').write('x')",
        f"exec(\"open('{marker}', 'w')\")",
        "().__class__.__bases__[0].__subclasses__()",
    ]
    for text in texts:
        with pytest.raises(PropertyError):
            parse(CONT, text)
    assert not marker.exists()
