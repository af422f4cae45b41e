"""Generated C (gcc, both dtypes, both modes) and generated Python against the reference
evaluator on hypothesis-generated trees: zero branch disagreements, equal status, outputs
bit-identical (double C, Python) or within the stated tolerance (float C)."""

from __future__ import annotations

import math
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from export import ExportError, generate_c, generate_python
from export.plan import features_read, nesting, subtree_sizes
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
    dumps,
    evaluate,
    leaf_index,
    load,
)
from icct.ir.floats import float32_at_least, float32_at_most, float32_below, float32_le_threshold
from tests.support.export_helpers import (
    GCC,
    Unit,
    compile_units,
    double_probes,
    expected_status,
    export_policies,
    float_probes,
    float_tolerance,
    import_module,
    needs_gcc,
    run_units,
    same_doubles,
)

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
FLOAT32_MAX = float(np.finfo(np.float32).max)


def run_and_check(units: list[Unit], workdir: Path, seed: int) -> None:
    """Compile ``units``, run each on its probes (double or float ones, by its dtype) and
    check every result against the reference."""
    inputs = [
        double_probes(u.policy, seed) if u.dtype == "double" else float_probes(u.policy, seed)
        for u in units
    ]
    results = run_units(compile_units(units, workdir), units, inputs)
    for u, X, got in zip(units, inputs, results, strict=True):
        check_c_results(u, X, got)


def check_c_results(u: Unit, X: np.ndarray, got: dict[str, np.ndarray]) -> None:
    p = u.policy
    X64 = X.astype(np.float64)
    where = f"{u.dtype}/{u.mode}/check {u.domain_check}"
    np.testing.assert_array_equal(got["leaf"], leaf_index(p, X64), err_msg=f"branches {where}")
    np.testing.assert_array_equal(
        got["status"] != 0, expected_status(p, X64, u.domain_check), err_msg=f"status {where}"
    )
    assert set(np.unique(got["status"])) <= {0, 1}
    # the batch entry point gives what one call per row gives, bit for bit
    np.testing.assert_array_equal(got["batch_status"], got["status"], err_msg=where)
    assert got["batch_bad"] == int(got["status"].sum()), where
    if p.is_discrete:
        np.testing.assert_array_equal(got["batch_values"], got["values"], err_msg=where)
    else:
        assert same_doubles(got["batch_values"], got["values"]).all(), where
    want = evaluate(p, X64)
    if p.is_discrete:
        np.testing.assert_array_equal(got["values"], want, err_msg=f"actions {where}")
        np.testing.assert_array_equal(got["proba_status"], got["status"], err_msg=where)
        probs = evaluate(p, X64, raw=True)
        if u.dtype == "float":
            probs = probs.astype(np.float32)
        assert same_doubles(got["proba"], probs).all(), f"probabilities {where}"
    elif u.dtype == "double":
        same = same_doubles(got["values"], want)
        bad = ~same.all(axis=1)
        assert not bad.any(), (
            where,
            dumps(p),
            X64[bad][:3].tolist(),
            got["values"][bad][:3].tolist(),
            want[bad][:3].tolist(),
        )
    else:
        y = got["values"].astype(np.float64)
        finite = np.isfinite(want) & (np.abs(X64).max(axis=1, initial=0) < 1e30)[:, None]
        tol = float_tolerance(p, X)
        with np.errstate(invalid="ignore"):
            ok = ~finite | (np.abs(y - want) <= tol)
        assert ok.all(), (where, X[~ok.all(axis=1)][:3], y[~ok][:3], want[~ok][:3])
        assert (np.isnan(y) == np.isnan(want))[finite | np.isnan(want)].all()


@needs_gcc
# No shrinking: every step would compile again (a failure prints the whole example).
@settings(
    max_examples=12,
    suppress_health_check=[HealthCheck.too_slow],
    deadline=None,
    phases=[Phase.explicit, Phase.reuse, Phase.generate],
)
@given(st.lists(export_policies(), min_size=1, max_size=5), st.integers(0, 2**31))
def test_generated_c_matches_reference(trees: list[Policy], seed: int) -> None:
    units = [
        Unit(p, dtype, mode, f"p{k}_{dtype}_{mode}")
        for k, p in enumerate(trees)
        for dtype in ("double", "float")
        for mode in ("nested", "table")
    ]
    units += [
        Unit(p, "double", mode, f"p{k}_unchecked_{mode}", domain_check=False)
        for k, p in enumerate(trees[:2])
        for mode in ("nested", "table")
    ]
    inputs = [
        double_probes(u.policy, seed) if u.dtype == "double" else float_probes(u.policy, seed)
        for u in units
    ]
    with tempfile.TemporaryDirectory() as tmp:
        exe = compile_units(units, Path(tmp))
        results = run_units(exe, units, inputs)
    for u, X, got in zip(units, inputs, results, strict=True):
        check_c_results(u, X, got)


@settings(max_examples=25, suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(export_policies(), st.integers(0, 2**31))
def test_generated_python_matches_reference(policy: Policy, seed: int) -> None:
    X = double_probes(policy, seed, count=60)
    want = evaluate(policy, X)
    leaves = leaf_index(policy, X)
    with tempfile.TemporaryDirectory() as tmp:
        for mode in ("nested", "table"):
            for check in (True, False):
                expected = expected_status(policy, X, check)
                mod = import_module(
                    policy, Path(tmp), f"gen_{mode}_{check}", mode, domain_check=check
                )
                for r, x in enumerate(X):
                    status, value = mod.evaluate(x.tolist())
                    assert mod.leaf(x) == leaves[r], (mode, x)
                    assert status == int(expected[r]), (mode, check, x)
                    if policy.is_discrete:
                        assert value == want[r]
                        assert mod.proba(x) == (status, evaluate(policy, x, raw=True).tolist())
                    else:
                        assert same_doubles(np.array(value), want[r]).all(), (mode, x, value)
                statuses, results = mod.evaluate_batch(X.tolist())
                assert statuses == [mod.evaluate(x)[0] for x in X.tolist()]
                assert (
                    results == [mod.evaluate(x)[1] for x in X.tolist()]
                    or same_doubles(np.array(results, dtype=float), want).all()
                )


@pytest.mark.parametrize(
    "t",
    [
        0.013,
        -0.35,
        0.1,
        -0.0,
        0.0,
        1e-300,
        -1e-300,
        5e-324,
        1e-45,
        1.401298464324817e-45,
        7.006492321624085e-46,
        3.4028234663852886e38,
        -3.4028234663852886e38,
        3.4028235677973366e38,
        3.4028235677973362e38,
        -3.4028235677973366e38,
        3.5e38,
        -3.5e38,
        1e300,
        -1e300,
        1.7976931348623157e308,
        -1.7976931348623157e308,
        16777217.0,
        -16777217.0,
    ],
)
def test_float_thresholds_decide_like_double(t: float) -> None:
    # Exhaustive near the threshold: f op t (float64) agrees with f <= F for every float32
    # f in a window of 64 neighbours around t's roundings, and the comparison is monotone in
    # f, so agreement at the window's ends extends to all floats beyond it.
    for op in ("<=", "<"):
        F = float32_le_threshold(op, t)
        assert np.float32(F) == F or math.isinf(F)
        centre = np.float32(F) if math.isfinite(F) else np.float32(math.copysign(FLOAT32_MAX, F))
        fs = [centre]
        lo = hi = centre
        for _ in range(32):
            with np.errstate(over="ignore"):
                lo = np.nextafter(lo, np.float32(-np.inf))
                hi = np.nextafter(hi, np.float32(np.inf))
            fs += [lo, hi]
        fs += [np.float32(v) for v in (np.inf, -np.inf, np.nan, FLOAT32_MAX, -FLOAT32_MAX)]
        for f in fs:
            d = float(f)
            want = d <= t if op == "<=" else d < t
            assert (f <= np.float32(F)) == want, (op, t, F, f)
    assert float32_at_most(t) <= t and float32_at_least(t) >= t
    assert float32_below(t) < t


def test_float_threshold_rounding_beyond_float_range() -> None:
    assert float32_at_most(1e300) == FLOAT32_MAX
    assert float32_at_most(-1e300) == -math.inf
    assert float32_at_least(1e300) == math.inf
    assert float32_at_least(-1e300) == -FLOAT32_MAX
    assert float32_below(-FLOAT32_MAX) == -math.inf


def deep_chain(depth: int) -> Policy:
    """A depth-``depth`` chain: split i sends x0 <= t_i to a linear leaf, else deeper."""
    nodes: list[object] = []
    for i in range(depth):
        k = len(nodes)
        nodes.append(None)
        nodes.append(LinearLeaf((LinearOutput(float(i), (Term(0, 0.5 + i),)),)))
        nodes[k] = Split(0, "<=" if i % 2 else "<", -1.0 + 2.0 * i / depth, k + 1, k + 2)
    nodes.append(ConstantLeaf((99.0,)))
    return Policy(
        "deep",
        [Input("x0", low=-2.0, high=2.0), Input("x1")],
        [Output("y", transform=Transform("clip", -50.0, 50.0))],
        nodes,
    )


@needs_gcc
def test_depth_500_chain_is_flat_nested_code(tmp_path: Path) -> None:
    """A long thin chain is nested code (auto decides by node count, not depth) that nests
    one level, in C and in Python; table mode still works."""
    policy = deep_chain(500)
    assert nesting(policy) == 1
    src = generate_c(policy, prefix="deep")["deep.c"]
    walk = src[src.index("deep_walk(") : src.index("\n}\n", src.index("deep_walk("))]
    assert "nested mode" in src.splitlines()[0]
    assert "\n    if (" in walk and "\n        if (" not in walk
    py = generate_python(policy, prefix="deep")["deep.py"]
    assert "_NODES" not in py and "\n            if " not in py
    units = [
        Unit(policy, d, m, f"deep_{d}_{m}") for d in ("double", "float") for m in ("auto", "table")
    ]
    inputs = [
        double_probes(policy, 1) if u.dtype == "double" else float_probes(policy, 1) for u in units
    ]
    results = run_units(compile_units(units, tmp_path), units, inputs)
    for u, X, got in zip(units, inputs, results, strict=True):
        check_c_results(u, X, got)
    assert len(set(results[0]["leaf"].tolist())) > 250  # the probes reach most leaves
    X = inputs[0]
    want = evaluate(policy, X)
    for mode in ("auto", "table"):
        mod = import_module(policy, tmp_path, f"deep_py_{mode}", mode)
        for x, w in zip(X, want, strict=True):
            assert same_doubles(np.array(mod.evaluate(x)[1]), w).all()


def test_auto_mode_decides_by_node_count(monkeypatch: pytest.MonkeyPatch) -> None:
    import export.c_codegen
    import export.python_codegen

    policy = load(EXAMPLES / "lane_change.json")
    assert "nested mode" in generate_c(policy)["policy.c"].splitlines()[0]
    assert "_NODES" not in generate_python(policy)["policy.py"]
    monkeypatch.setattr(export.c_codegen, "AUTO_NODES", len(policy.nodes) - 1)
    monkeypatch.setattr(export.python_codegen, "AUTO_NODES", len(policy.nodes) - 1)
    assert "table mode" in generate_c(policy)["policy.c"].splitlines()[0]
    assert "_NODES" in generate_python(policy)["policy.py"]


def test_generated_c_guards_and_checks_only_what_the_tree_reads() -> None:
    policy = load(EXAMPLES / "lane_change.json")
    read = features_read(policy)
    src = generate_c(policy)["policy.c"]
    assert "#if DBL_MANT_DIG != 53" in src and "sizeof(double_t) == sizeof(double)" in src
    assert "#if FLT_MANT_DIG != 24" in generate_c(policy, dtype="float")["policy.c"]
    status = src[src.index("_status(") : src.index("}", src.index("_status("))]
    for i in range(len(policy.inputs)):
        assert (f"in[{i}]" in status) == (i in read), i
    unchecked = generate_c(policy, domain_check=False)
    assert "return 0;" in unchecked["policy.c"] and "unsafe" in unchecked["policy.h"]
    assert "no domain check" in generate_python(policy, domain_check=False)["policy.py"]


def test_generated_code_is_deterministic_and_names_the_digest() -> None:
    policy = load(EXAMPLES / "inverted_pendulum.json")
    from icct.ir import digest

    sha = digest(policy)
    for dtype in ("double", "float"):
        for mode in ("nested", "table"):
            a = generate_c(policy, prefix="pend", dtype=dtype, mode=mode)
            assert a == generate_c(
                load(EXAMPLES / "inverted_pendulum.json"), prefix="pend", dtype=dtype, mode=mode
            )
            assert all(sha in text for text in a.values())
    py = generate_python(policy, prefix="pend")
    assert py == generate_python(policy, prefix="pend") and sha in py["pend.py"]


def test_c_literals_are_exact_hex() -> None:
    src = generate_c(load(EXAMPLES / "inverted_pendulum.json"))["policy.c"]
    assert "0x1.a9fbe76c8b439p-7" in src  # 0.013 exactly
    assert "0.013" not in src.split("*/")[-1]  # decimal only in comments


@pytest.mark.parametrize(
    "prefix", ["", "1abc", "a-b", "int", "return", "class", "_x", "x y", "math", "a" * 64, "é"]
)
def test_bad_prefix_is_refused(prefix: str) -> None:
    policy = load(EXAMPLES / "inverted_pendulum.json")
    with pytest.raises(ExportError):
        generate_c(policy, prefix=prefix)
    if prefix not in ("math",):
        with pytest.raises(ExportError):
            generate_python(policy, prefix=prefix)


def test_bad_options_are_refused() -> None:
    policy = load(EXAMPLES / "inverted_pendulum.json")
    with pytest.raises(ExportError, match="dtype"):
        generate_c(policy, dtype="half")
    with pytest.raises(ExportError, match="mode"):
        generate_c(policy, mode="flat")
    with pytest.raises(ExportError, match="shadows"):
        generate_python(policy, prefix="json")
    assert issubclass(ExportError, ValueError)


@needs_gcc
def test_no_fused_multiply_add_even_in_gnu_mode(tmp_path: Path) -> None:
    # GNU C modes contract a*b + c into an FMA by default on FMA hardware, which would change
    # the rounding; the generated pragma must prevent it.
    policy = load(EXAMPLES / "inverted_pendulum.json")
    for mode in ("nested", "table"):
        files = generate_c(policy, prefix="pend", mode=mode)
        for name, text in files.items():
            (tmp_path / name).write_text(text)
        asm = subprocess.run(
            [
                GCC or "gcc",
                "-std=gnu99",
                "-O3",
                "-march=haswell",
                "-S",
                "-o",
                "-",
                str(tmp_path / "pend.c"),
            ],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        assert "mulsd" in asm or "mulpd" in asm  # it did compile the arithmetic
        assert "fma" not in asm.lower(), mode


@needs_gcc
def test_examples_compile_and_match(tmp_path: Path) -> None:
    units = []
    for name in ("inverted_pendulum", "lane_change"):
        p = load(EXAMPLES / f"{name}.json")
        units += [
            Unit(p, d, m, f"{name}_{d}_{m}")
            for d in ("double", "float")
            for m in ("nested", "table")
        ]
    run_and_check(units, tmp_path, 3)


@needs_gcc
def test_nested_code_is_written_once_and_big_trees_mark_the_smaller_side(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Nested mode writes the tree's code once (inlined into eval; the leaf id and the
    probabilities walk the node table). Beyond ``HINT_NODES`` nodes the smaller side of
    each split is marked unlikely, and that code computes the same results."""
    import export.c_codegen

    monkeypatch.setattr(export.c_codegen, "HINT_NODES", 0)
    names = ("inverted_pendulum", "lane_change")
    policies = [load(EXAMPLES / f"{n}.json") for n in names] + [deep_chain(60)]
    units, marked = [], 0
    for k, p in enumerate(policies):
        lines = generate_c(p, prefix=f"h{k}", mode="nested")[f"h{k}.c"].splitlines()
        branches = [line for line in lines if "if (" in line and "/* node " in line]
        splits = [n for n in p.nodes if isinstance(n, Split)]
        size = subtree_sizes(p)
        assert len(branches) == len(splits)
        hinted = [line for line in branches if f"H{k}_SMALLER(" in line]
        assert len(hinted) == sum(size[n.true] != size[n.false] for n in splits)
        marked += len(hinted)
        units += [Unit(p, d, "nested", f"h{k}_{d}") for d in ("double", "float")]
    assert marked > 50
    run_and_check(units, tmp_path, 5)
