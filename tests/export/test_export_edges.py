"""Edge cases found in review: extreme thresholds and constants, very wide leaves, names
beyond the Basic Multilingual Plane, and what generated Python accepts as an input."""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from export import ExportError, generate_c, generate_python, to_dot, to_text
from icct.ir import (
    ConstantLeaf,
    Input,
    LinearLeaf,
    LinearOutput,
    Output,
    Policy,
    Split,
    Term,
    Transform,
    evaluate,
    leaf_index,
)
from tests.export.test_export_codegen import check_c_results
from tests.support.export_helpers import (
    Unit,
    compile_units,
    double_probes,
    expected_status,
    float_probes,
    import_module,
    needs_gcc,
    run_units,
    same_doubles,
)

DMAX = sys.float_info.max


def check_python(policy: Policy, X: np.ndarray, tmp: Path, modes: tuple[str, ...]) -> None:
    want, leaves = evaluate(policy, X), leaf_index(policy, X)
    inside = ~expected_status(policy, X)
    for mode in modes:
        mod = import_module(policy, tmp, f"edge_{mode}", mode)
        for r, x in enumerate(X):
            status, value = mod.evaluate(x.tolist())
            assert mod.leaf(x.tolist()) == leaves[r], (mode, x)
            assert status == (0 if inside[r] else 1), (mode, x)
            assert same_doubles(np.array(value), want[r]).all(), (mode, x, value, want[r])


def lowest_threshold() -> Policy:
    """``x < -DBL_MAX``: the table form ``x <= nextafter(t, -inf)`` compares with -inf."""
    return Policy(
        "low",
        [Input("x")],
        [Output("y")],
        [Split(0, "<", -DMAX, 1, 2), ConstantLeaf((1.0,)), ConstantLeaf((2.0,))],
    )


def test_python_table_mode_compares_with_minus_infinity(tmp_path: Path) -> None:
    # Was: the table held the literal ``-inf``, so importing the module raised NameError.
    X = np.array([[-DMAX], [-math.inf], [math.nan], [0.0], [DMAX], [math.inf]])
    check_python(lowest_threshold(), X, tmp_path, ("nested", "table"))


@needs_gcc
def test_c_compares_with_minus_infinity(tmp_path: Path) -> None:
    policy = lowest_threshold()
    units = [
        Unit(policy, d, m, f"low_{d}_{m}") for d in ("double", "float") for m in ("nested", "table")
    ]
    inputs = [
        double_probes(policy, 2) if u.dtype == "double" else float_probes(policy, 2) for u in units
    ]
    for u, X, got in zip(
        units, inputs, run_units(compile_units(units, tmp_path), units, inputs), strict=True
    ):
        check_c_results(u, X, got)


def test_python_nested_mode_sums_thousands_of_terms(tmp_path: Path) -> None:
    # Was: one ``u = b + c0 * x0 + ...`` expression of 3000 terms, and CPython's compiler
    # gave up with RecursionError when the module was imported.
    n = 3000
    rng = np.random.default_rng(4)
    coefs = rng.normal(size=n) * 10.0 ** rng.integers(-5, 5, n)
    leaf = LinearLeaf(
        (
            LinearOutput(0.1, tuple(Term(i, float(c)) for i, c in enumerate(coefs))),
            LinearOutput(-2.0, (Term(n - 1, 3.0), Term(0, -1.5))),
        )
    )
    policy = Policy(
        "wide",
        [Input(f"x{i}", "", -1.0, 1.0) for i in range(n)],
        [Output("y", transform=Transform("tanh_affine", -1.0, 5.0)), Output("z")],
        [Split(0, "<=", 0.0, 1, 2), leaf, ConstantLeaf((1.0, 2.0))],
    )
    X = rng.uniform(-1.0, 1.0, (6, n))
    X[:3, 0] = -0.5
    check_python(policy, X, tmp_path, ("nested", "table"))


def test_generated_python_rejects_text_inputs(tmp_path: Path) -> None:
    # The reference refuses strings ("inputs must be real numbers"); generated Python used
    # to read "0.5" and "nan" as numbers through float().
    policy = Policy(
        "p",
        [Input("a", "", -1.0, 1.0), Input("b")],
        [Output("y")],
        [Split(0, "<=", 0.0, 1, 2), ConstantLeaf((1.0,)), ConstantLeaf((2.0,))],
    )
    for mode in ("nested", "table"):
        mod = import_module(policy, tmp_path, f"text_{mode}", mode)
        for bad in (["0.5", 1.0], [b"1", 0.0], "12"):
            with pytest.raises(TypeError):
                mod.evaluate(bad)
            with pytest.raises(TypeError):
                mod.leaf(bad)
        with pytest.raises(ValueError):
            mod.evaluate([0.5])
        with pytest.raises(ValueError):
            mod.evaluate([0.5, 1.0, 2.0])
        # b is never read: nested code does not look at it (it cannot change the result)
        if mode == "nested":
            assert mod.evaluate([0.5, "nan"]) == (0, [2.0])
        else:
            with pytest.raises(TypeError):
                mod.evaluate([0.5, "nan"])
        # numbers of every real kind are read as float64, as the reference reads them
        for good in ([True, 3], [np.float32(0.25), np.int64(2)], np.array([-0.5, 7.0])):
            assert mod.evaluate(good) == (0, list(evaluate(policy, np.asarray(good, dtype=float))))


ASTRAL = "gap\U000f0000\U000e0041x"  # private use and a tag character: not printable


def test_text_names_beyond_the_bmp_read_back_exactly() -> None:
    # Was: "\uf0000", which JSON reads as U+F000 followed by "0".
    policy = Policy(
        "q\U000f0001",
        [Input(ASTRAL, "m\U000f0002", -1.0, 1.0)],
        [Output("y")],
        [Split(0, "<=", 0.0, 1, 2), ConstantLeaf((1.0,)), ConstantLeaf((2.0,))],
    )
    for style in ("paragraph", "rules"):
        text = to_text(policy, style)
        assert text.isascii() or "\U000f0000" not in text
        quoted = re.findall(r'"(?:[^"\\]|\\.)*"', text)
        assert json.dumps(ASTRAL) in quoted
        assert ASTRAL in [json.loads(q) for q in quoted]
        assert "m\U000f0002" in [json.loads(q) for q in quoted]
    dot = to_dot(policy)
    assert "U000f0001" in dot and "uf0001" not in dot


def test_boundaries_and_values_never_print_as_infinity() -> None:
    # Was: the largest double as a "<" threshold printed "1.798e308", which reads as inf.
    policy = Policy(
        "big",
        [Input("x")],
        [Output("y")],
        [Split(0, "<", DMAX, 1, 2), ConstantLeaf((DMAX,)), ConstantLeaf((-DMAX,))],
    )
    for precision in (1, 4, 16):
        for text in (
            to_text(policy, "rules", precision=precision),
            to_dot(policy, precision=precision),
        ):
            numbers = re.findall(r"-?\d[\d.]*e-?\d+", text)
            assert numbers and all(math.isfinite(float(s)) for s in numbers), text


def beyond_float(transform: Transform, bias: float, coef: float) -> Policy:
    return Policy(
        "bf",
        [Input("x", "", -1.0, 1.0)],
        [Output("y", transform=transform)],
        [
            Split(0, "<=", 0.0, 1, 2),
            ConstantLeaf((0.5,)),
            LinearLeaf((LinearOutput(bias, (Term(0, coef),)),)),
        ],
    )


@pytest.mark.parametrize(
    "policy",
    [
        beyond_float(Transform("tanh_affine", -3e38, 3e38), 0.0, 1.0),  # span 6e38
        beyond_float(Transform(), 1e39, 1.0),
        beyond_float(Transform(), 0.0, -1e39),
    ],
)
def test_float_variant_refuses_constants_beyond_float(policy: Policy) -> None:
    # Was: the constant became an infinity and the controller returned inf or NaN (always,
    # for the tanh_affine span) where the reference output is an ordinary number.
    with pytest.raises(ExportError, match="beyond the range of float"):
        generate_c(policy, dtype="float")
    generate_c(policy, dtype="double")


@needs_gcc
def test_float_variant_clip_bounds_beyond_float_still_compile(tmp_path: Path) -> None:
    policy = beyond_float(Transform("clip", -1e39, 1e39), 0.5, 2.0)
    units = [Unit(policy, "float", m, f"clipf_{m}") for m in ("nested", "table")]
    inputs = [float_probes(policy, 3) for _ in units]
    for u, X, got in zip(
        units, inputs, run_units(compile_units(units, tmp_path), units, inputs), strict=True
    ):
        check_c_results(u, X, got)


def test_nan_never_becomes_a_literal() -> None:
    from export.literals import c_double, c_float, py_float

    for f in (c_double, c_float, py_float):
        with pytest.raises(ValueError):
            f(math.nan)
    assert py_float(-math.inf) == "(-math.inf)" and py_float(math.inf) == "math.inf"
    assert generate_python(lowest_threshold(), mode="table")  # no NameError source


def test_markdown_names_cannot_break_the_heading_or_the_table() -> None:
    # Was: a name or unit holding a line break started a new heading, list or table row.
    policy = Policy(
        "t\n# Injected heading",
        [Input("a\n| x | y |", "m\n\n- list", -1.0, 1.0), Input("b")],
        [Output("y")],
        [Split(0, "<=", 0.0, 1, 2), ConstantLeaf((1.0,)), ConstantLeaf((2.0,))],
    )
    lines = to_text(policy, "markdown").splitlines()
    assert [line for line in lines if line.startswith("#")] == [
        lines[0],
        "## Rules (2, one per reachable leaf)",
    ]
    assert not any(line.startswith("- ") for line in lines)
    table = [line for line in lines if line.startswith("|")]
    assert len(table) == 2 + len(policy.inputs)
    for row in table:
        assert len(re.findall(r"(?<!\\)\|", row)) == 4, row


def test_one_rule_is_one_rule() -> None:
    policy = Policy("c", [Input("x")], [Output("y")], [ConstantLeaf((1.0,))])
    assert "There is 1 rule, one per leaf" in to_text(policy)
    lane = to_text(
        Policy(
            "d",
            [Input("x", "", 0.0, 1.0)],
            [Output("y")],
            [Split(0, "<=", 2.0, 1, 2), ConstantLeaf((1.0,)), ConstantLeaf((2.0,))],
        )
    )
    assert "There is 1 rule" in lane and "In every case, y = 1." in lane  # leaf 2 unreachable


def test_descriptions_carry_no_terminal_escapes() -> None:
    # Was: the description went out verbatim apart from white space, so "\x1b[2J" in a
    # policy file cleared the terminal of whoever ran `icct render --format text`.
    policy = Policy(
        "e",
        [Input("x")],
        [Output("y")],
        [ConstantLeaf((1.0,))],
        description="clear\x1b[2J\x07 me\u2028now\u200f",
    )
    for style in ("paragraph", "rules", "markdown"):
        text = to_text(policy, style)
        assert all(ch.isprintable() or ch == "\n" for ch in text), (style, text)
    assert "clear\\u001b[2J\\u0007 me now\\u200f" in to_text(policy)
