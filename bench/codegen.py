"""Nanoseconds per call of generated controllers (``export.generate_c/generate_python``),
side by side with the peers' generated code for the same trees, in one run.

Cases, all timed on the same pre-generated random inputs:

- ``icct16``: an ICCT-shaped tree (``benchlib.icct_tree``: complete depth 4, 16 leaves, 12
  inputs declared on [-4, 4], 2 ``tanh_affine`` outputs, every leaf output linear in 2
  features). Generated C (double and float, nested and table, with and without the domain
  check), generated Python (nested and table, one row per call and ``evaluate_batch``),
  and the reference evaluator ``icct.ir.evaluate`` per row and batched. The peers cannot
  express linear leaves, so this case has none.
- ``sk4``, ``sk10``, ``sk20``: scikit-learn regression trees of depth 4, 10 and 20 (12
  features), and ``chain500``: a depth-500 chain (each split peels one leaf off), imported
  with ``from_sklearn`` (unbounded domains, so our domain check is a finiteness check of
  every input the tree reads). Ours (the default ``auto`` mode, and nested/table, domain
  check on) against m2cgen's C, TL2cgen's C (the same tree as a one-tree forest; its
  ``union Entry`` rows are prepared before timing, which favours it) and emlearn's C (its
  float ``inline`` trees; emlearn prints thresholds with 6 digits, so its decisions differ
  from scikit-learn's on some rows: the check column says on how many). Generated Python
  per row against m2cgen's Python on sk4 and sk10.
- ``big200k``: a random 200k-leaf IR tree compiled with the default options (auto), to
  check that a tree that size compiles in well under 30 s (auto writes tables beyond
  ``export.c_codegen.AUTO_NODES`` nodes; sk20, at 34,349 nodes, is nested code, and its
  row shows the compile time).

C is compiled with ``gcc -O2 -std=c99`` (each generated file in its own translation unit,
as a user links it) and timed by a harness loop that calls the entry point on every input
row (4096 rows, repeated) and reports the median over runs of elapsed/calls
(``clock_gettime(CLOCK_MONOTONIC)``). Python numbers use ``time.perf_counter`` (median of
runs after a warm-up). Every result is checked before timing: ours bit-identical to the
reference evaluator (double) or within its stated tolerance (float), peers against
scikit-learn's ``predict``. The machine the numbers come from may be shared with other
work: compare the ratios measured in one run, not absolute numbers across runs.

Run from the repository root::

    .venv/bin/python bench/codegen.py            # writes bench/results/codegen.json
    .venv/bin/python bench/codegen.py --quick    # fewer calls and runs
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from benchlib import icct_tree, seconds_per_call
from sklearn.ensemble import RandomForestRegressor

import export.c_codegen
from export import generate_c, generate_python
from icct.ir import ConstantLeaf, Input, Output, Policy, Split, evaluate, from_sklearn, stats

RESULTS = Path(__file__).resolve().parent / "results" / "codegen.json"
ROWS = 4096
CFLAGS = ["-O2", "-std=c99"]
GCC = shutil.which("gcc") or "gcc"
TARGET_RATIO = 1.2  # ours within 1.2x of the fastest peer
PEERS = ("m2cgen C", "TL2cgen C", "emlearn C (float)")
COMPILE_SECONDS = 30.0  # a 200k-leaf tree compiles by default within this

HARNESS = """\
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
{include}

static double now(void)
{{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}}

/* argv: inputs file, rows, repetitions per run, runs, file for the outputs of one pass */
int main(int argc, char **argv)
{{
    long rows, reps, runs, r, k, run;
    {t} *x;
    {y_t} y[{n_out}];
    double sink = 0.0;
    int st = 0;
    FILE *f;
    if (argc != 6) return 2;
    rows = atol(argv[2]); reps = atol(argv[3]); runs = atol(argv[4]);
    x = malloc(sizeof({t}) * rows * {n_in});
    f = fopen(argv[1], "rb");
    if (!x || !f || fread(x, sizeof({t}), rows * {n_in}, f) != (size_t)(rows * {n_in})) return 3;
    fclose(f);
    f = fopen(argv[5], "wb");
    for (r = 0; r < rows; ++r) {{
        {call}
        fwrite(y, sizeof({y_t}), {n_out}, f);
    }}
    fclose(f);
    for (run = 0; run < runs; ++run) {{
        double t0 = now(), t1;
        for (k = 0; k < reps; ++k)
            for (r = 0; r < rows; ++r) {{
                {call}
                sink += (double)y[0];
            }}
        t1 = now();
        printf("%.6f\\n", 1e9 * (t1 - t0) / (double)(reps * rows));
    }}
    fprintf(stderr, "%g %d\\n", sink, st);
    free(x);
    return 0;
}}
"""


def compile_c(d: Path, sources: dict[str, str], extra: list[str] | None = None) -> float:
    """Write ``sources`` into ``d`` and compile each .c to an object; the seconds gcc took."""
    d.mkdir(parents=True, exist_ok=True)
    for name, text in sources.items():
        (d / name).write_text(text)
    start = time.perf_counter()
    for name in sources:
        if name.endswith(".c"):
            subprocess.run(
                [
                    GCC,
                    *CFLAGS,
                    *(extra or []),
                    "-c",
                    str(d / name),
                    "-o",
                    str(d / (name[:-2] + ".o")),
                ],
                check=True,
            )
    return time.perf_counter() - start


class Timer:
    """A compiled harness, timed later together with the others of its case: one run of
    each in turn, ``runs`` rounds, so that a change in the machine's load hits every
    implementation alike (the machine may be shared)."""

    def __init__(self, argv: list[str]) -> None:
        self.argv = argv
        self.samples: list[float] = []

    def run_once(self) -> None:
        out = subprocess.run(self.argv, capture_output=True, text=True, check=True).stdout
        self.samples.append(float(out.split()[0]))

    @property
    def ns(self) -> float:
        return statistics.median(self.samples)


def time_c(
    d: Path,
    sources: dict[str, str],
    include: str,
    call: str,
    in_t: str,
    y_t: str,
    n_out: int,
    data: bytes,
    n_in: int,
    calls: int,
    runs: int,
) -> tuple[Timer, np.ndarray, float]:
    """A timer of ``call`` (ns per call, measured later), the outputs of one pass, and the
    compile seconds."""
    seconds = compile_c(d, sources)
    (d / "harness.c").write_text(
        HARNESS.format(include=include, t=in_t, y_t=y_t, n_in=n_in, n_out=n_out, call=call)
    )
    objects = [str(d / (n[:-2] + ".o")) for n in sources if n.endswith(".c")]
    subprocess.run(
        [GCC, *CFLAGS, "-o", str(d / "run"), str(d / "harness.c"), *objects, "-lm"], check=True
    )
    (d / "in.bin").write_bytes(data)
    reps = max(1, calls // ROWS)
    argv = [str(d / "run"), str(d / "in.bin"), str(ROWS), str(reps), "1", str(d / "out.bin")]
    timer = Timer(argv)
    timer.run_once()  # also writes the outputs of one pass
    np_t = {"double": np.float64, "float": np.float32, "int": np.int32}[y_t]
    values = np.frombuffer((d / "out.bin").read_bytes(), dtype=np_t).reshape(ROWS, n_out)
    timer.samples.clear()  # the warm-up does not count
    return timer, values, seconds


def load_module(path: Path, name: str) -> Any:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def ours_c(
    work: Path,
    policy: Policy,
    name: str,
    X: np.ndarray,
    calls: int,
    runs: int,
    dtype: str = "double",
    mode: str = "auto",
    domain_check: bool = True,
) -> tuple[Timer, str, float]:
    files = generate_c(policy, prefix=name, dtype=dtype, mode=mode, domain_check=domain_check)
    np_t = np.float32 if dtype == "float" else np.float64
    ns, got, seconds = time_c(
        work / name,
        files,
        f'#include "{name}.h"',
        f"st += {name}_eval(x + r * {X.shape[1]}, y);",
        dtype,
        dtype,
        len(policy.outputs),
        np.ascontiguousarray(X, np_t).tobytes(),
        X.shape[1],
        calls,
        runs,
    )
    want = evaluate(policy, X.astype(np.float32).astype(np.float64) if dtype == "float" else X)
    if dtype == "double":
        assert np.array_equal(got, want), f"{name}: generated C differs from the reference"
        return ns, "bit-identical to the reference", seconds
    err = float(np.max(np.abs(got - want)))
    assert err < 1e-5, f"{name}: float variant off by {err}"
    return ns, f"max |float - reference| = {err:.2e}", seconds


def sklearn_tree(rng: np.random.Generator, depth: int) -> RandomForestRegressor:
    """A one-tree forest without bootstrap or feature sampling: one plain regression tree
    (``estimators_[0]``), importable by TL2cgen, which reads forests only."""
    n = 40_000 if depth > 10 else 20_000
    X = rng.normal(size=(n, 12))
    y = X[:, 0] - 2.0 * np.sin(X[:, 1]) + 0.5 * X[:, 2] * X[:, 3] + 0.1 * rng.normal(size=n)
    return RandomForestRegressor(
        n_estimators=1, bootstrap=False, max_features=None, max_depth=depth, random_state=0
    ).fit(X, y)


def chain_tree() -> RandomForestRegressor:
    """A depth-500 chain: on x = 0..600 with y growing like e^x, the best split always
    peels off the largest remaining sample."""
    X = np.arange(600, dtype=np.float64).reshape(-1, 1)
    y = np.minimum(np.exp(np.arange(600, dtype=np.float64)), 1e300)
    return RandomForestRegressor(
        n_estimators=1, bootstrap=False, max_features=None, max_depth=500, random_state=0
    ).fit(X, y)


EMLEARN_MAX_LEAVES = 4_000


def peers(
    work: Path,
    case: str,
    forest: RandomForestRegressor,
    X: np.ndarray,
    calls: int,
    runs: int,
    add: Any,
) -> None:
    """m2cgen, TL2cgen and emlearn C for ``forest.estimators_[0]``, checked and timed."""
    import emlearn
    import m2cgen
    import tl2cgen
    import treelite

    tree = forest.estimators_[0]
    want = tree.predict(X)
    n_in = X.shape[1]
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 20_000))  # m2cgen on the chain
    code = m2cgen.export_to_c(tree)
    ns, got, sec = time_c(
        work / f"{case}_m2cgen",
        {"m2cgen_tree.c": code},
        "double score(double * input);",
        f"y[0] = score(x + r * {n_in});",
        "double",
        "double",
        1,
        np.ascontiguousarray(X).tobytes(),
        n_in,
        calls,
        runs,
    )
    differ = int((got[:, 0] != want).sum())
    add(case, "m2cgen C", ns, f"{differ} rows differ from predict", sec)
    tl_dir = work / f"{case}_tl2cgen"
    tl2cgen.generate_c_code(treelite.sklearn.import_model(forest), str(tl_dir), params={})
    sources = {n: (tl_dir / n).read_text() for n in ("main.c", "header.h")}
    entries = np.ascontiguousarray(X).tobytes()  # union Entry {int missing; double fvalue}
    ns, got, sec = time_c(
        tl_dir,
        sources,
        '#include "header.h"',
        f"y[0] = 0.0; predict((union Entry *)(x + r * {n_in}), 0, y);",
        "double",
        "double",
        1,
        entries,
        n_in,
        calls,
        runs,
    )
    differ = int((got[:, 0] != want).sum())
    add(case, "TL2cgen C", ns, f"{differ} rows differ from predict", sec)
    leaves = int(tree.tree_.n_leaves)
    if leaves > EMLEARN_MAX_LEAVES:
        add(
            case,
            "emlearn C (float)",
            math.nan,
            f"skipped: {leaves} leaves (emlearn.convert de-duplicates leaves pairwise, "
            f"quadratic in the leaves: over 10 minutes for a depth-20 tree)",
        )
        return
    em_dir = work / f"{case}_emlearn"
    em_dir.mkdir(parents=True, exist_ok=True)
    try:
        em = emlearn.convert(tree, method="inline", dtype="float", return_type="regressor")
        em.save(file=str(em_dir / "emtree.h"), name="emtree")
    except (ArithmeticError, ValueError) as exc:  # float32 cannot hold the chain's leaves
        add(case, "emlearn C (float)", math.nan, f"cannot export: {type(exc).__name__}: {exc}")
        return
    ns, got, sec = time_c(
        em_dir,
        {"emtree.c": '#include "emtree.h"\n'},
        "float emtree_predict(const float *features, int features_length);",
        f"y[0] = emtree_predict(x + r * {n_in}, {n_in});",
        "float",
        "float",
        1,
        np.ascontiguousarray(X, np.float32).tobytes(),
        n_in,
        calls,
        runs,
    )
    differ = int((got[:, 0].astype(np.float64) != want.astype(np.float32)).sum())
    add(case, "emlearn C (float)", ns, f"{differ} rows differ from predict (as float)", sec)


def random_tree(rng: np.random.Generator, leaves: int, n_in: int = 10) -> Policy:
    """A random IR tree with ``leaves`` constant leaves (splits drawn top down)."""
    nodes: list[Any] = [None]
    frontier = [0]
    count = 1
    while count < leaves:
        k = int(rng.integers(len(frontier)))
        i = frontier[k]
        frontier[k] = frontier[-1]
        frontier.pop()
        t, f = len(nodes), len(nodes) + 1
        nodes[i] = Split(int(rng.integers(n_in)), "<=", float(rng.normal()), t, f)
        nodes += [None, None]
        frontier += [t, f]
        count += 1
    for i in frontier:
        nodes[i] = ConstantLeaf((float(rng.normal()),))
    return Policy("random", [Input(f"x{i}") for i in range(n_in)], [Output("y")], nodes)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer calls and runs")
    parser.add_argument("--out", type=Path, default=RESULTS, help="JSON results file")
    args = parser.parse_args(argv)
    calls, runs = (400_000, 5) if args.quick else (2_000_000, 9)
    repeats, min_run = (3, 0.02) if args.quick else (7, 0.1)
    rng = np.random.default_rng(2024)
    rows: list[dict[str, Any]] = []

    pending: list[dict[str, Any]] = []

    def add(
        case: str, impl: str, ns: float | Timer, check: str, compile_s: float | None = None
    ) -> None:
        pending.append(
            {
                "case": case,
                "implementation": impl,
                "ns_per_call": ns,
                "check": check,
                "compile_seconds": compile_s,
            }
        )

    def flush() -> None:
        """Time the case's C harnesses round by round, then print and keep its rows."""
        timers = [r["ns_per_call"] for r in pending if isinstance(r["ns_per_call"], Timer)]
        for _ in range(runs):
            for timer in timers:
                timer.run_once()
        for r in pending:
            if isinstance(r["ns_per_call"], Timer):
                r["ns_per_call"] = r["ns_per_call"].ns
            comp = (
                f"{r['compile_seconds']:6.2f} s" if r["compile_seconds"] is not None else f"{'':>8}"
            )
            print(
                f"{r['case']:<9}{r['implementation']:<40}{r['ns_per_call']:>11.1f} {comp}"
                f"   {r['check']}",
                flush=True,
            )
        rows.extend(pending)
        pending.clear()

    print("note: this machine may be shared with other work; read the ratios within this run")
    print(f"{'case':<9}{'implementation':<40}{'ns/call':>11} {'compile':>8}   check")
    print("-" * 110)
    icct = icct_tree(rng, bound=4.0)
    X12 = rng.normal(size=(ROWS, 12))
    trees: dict[str, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for dtype in ("double", "float"):
            for mode in ("nested", "table"):
                ns, check, sec = ours_c(
                    work, icct, f"icct_{dtype}_{mode}", X12, calls, runs, dtype, mode
                )
                add("icct16", f"ours C {dtype} {mode}", ns, check, sec)
        ns, check, sec = ours_c(work, icct, "icct_nocheck", X12, calls, runs, domain_check=False)
        add("icct16", "ours C double auto, no domain check", ns, check, sec)
        for mode in ("nested", "table"):
            ((fname, text),) = generate_python(icct, prefix=f"gen_{mode}", mode=mode).items()
            (work / fname).write_text(text)
            mod = load_module(work / fname, f"bench_gen_{mode}")
            rows_list = X12[:1000].tolist()
            assert all(mod.evaluate(x)[1] == list(evaluate(icct, x)) for x in rows_list[:200])
            it = iter(range(10**12))
            t = seconds_per_call(
                lambda m=mod, xs=rows_list, i=it: m.evaluate(xs[next(i) % 1000]), repeats, min_run
            )
            add("icct16", f"ours Python {mode}, one row per call", t * 1e9, "bit-identical")
            t = seconds_per_call(
                lambda m=mod, xs=rows_list: m.evaluate_batch(xs), repeats, min_run
            ) / len(rows_list)
            add("icct16", f"ours Python {mode}, evaluate_batch", t * 1e9, "bit-identical")
        t = seconds_per_call(lambda: evaluate(icct, X12[0]), repeats, min_run)
        add("icct16", "reference evaluate, one row per call", t * 1e9, "(the reference)")
        big = rng.normal(size=(10_000, 12))
        t = seconds_per_call(lambda: evaluate(icct, big), repeats, min_run) / len(big)
        add("icct16", "reference evaluate, 10k-row batch", t * 1e9, "(the reference)")
        trees["icct16"] = {"depth": stats(icct).depth, "leaves": stats(icct).leaves}
        flush()

        forests = {
            "sk4": sklearn_tree(rng, 4),
            "sk10": sklearn_tree(rng, 10),
            "sk20": sklearn_tree(rng, 20),
            "chain500": chain_tree(),
        }
        for case, forest in forests.items():
            policy = from_sklearn(forest.estimators_[0])
            s = stats(policy)
            trees[case] = {"depth": s.depth, "leaves": s.leaves, "nodes": s.nodes}
            X = (
                rng.uniform(0, 600, size=(ROWS, 1))
                if case == "chain500"
                else rng.normal(size=(ROWS, 12))
            )
            modes = ["auto", "nested", "table"]
            for mode in modes:
                if mode == "nested" and s.nodes > 20_000:
                    continue  # auto writes this same nested code: compiled once, not twice
                ns, check, sec = ours_c(work, policy, f"{case}_{mode}", X, calls, runs, mode=mode)
                chosen = "nested" if s.nodes <= export.c_codegen.AUTO_NODES else "table"
                label = f"ours C auto ({chosen})" if mode == "auto" else f"ours C {mode}"
                add(case, label, ns, check, sec)
            ns, check, sec = ours_c(
                work, policy, f"{case}_nocheck", X, calls, runs, domain_check=False
            )
            add(case, "ours C auto, no domain check", ns, check, sec)
            peers(work, case, forest, X, calls, runs, add)
            if case in ("sk4", "sk10"):
                import m2cgen

                ((fname, text),) = generate_python(policy, prefix=f"py_{case}").items()
                (work / fname).write_text(text)
                mod = load_module(work / fname, f"bench_py_{case}")
                (work / f"m2c_{case}.py").write_text(m2cgen.export_to_python(forest.estimators_[0]))
                m2 = load_module(work / f"m2c_{case}.py", f"bench_m2c_{case}")
                xs = X[:1000].tolist()
                assert all(mod.evaluate(x)[1][0] == float(evaluate(policy, x)[0]) for x in xs[:200])
                it = iter(range(10**12))
                t = seconds_per_call(
                    lambda m=mod, i=it, xs=xs: m.evaluate(xs[next(i) % 1000]), repeats, min_run
                )
                add(case, "ours Python auto, one row per call", t * 1e9, "bit-identical")
                t = seconds_per_call(
                    lambda m=mod, xs=xs: m.evaluate_batch(xs), repeats, min_run
                ) / len(xs)
                add(case, "ours Python auto, evaluate_batch", t * 1e9, "bit-identical")
                it = iter(range(10**12))
                t = seconds_per_call(
                    lambda m=m2, i=it, xs=xs: m.score(xs[next(i) % 1000]), repeats, min_run
                )
                add(case, "m2cgen Python, one row per call", t * 1e9, "(peer)")

            flush()

        big_tree = random_tree(rng, 200_000)
        start = time.perf_counter()
        files = generate_c(big_tree, prefix="big")
        gen_s = time.perf_counter() - start
        mode_chosen = "table" if "table mode" in files["big.c"].splitlines()[0] else "nested"
        compile_s = compile_c(work / "big", files)
        size = (work / "big" / "big.o").stat().st_size
        print(
            f"\nbig200k: {stats(big_tree).leaves} leaves, default mode {mode_chosen}: "
            f"generated in {gen_s:.1f} s, gcc -O2 {compile_s:.1f} s, object "
            f"{size / 1e6:.1f} MB"
        )
        trees["big200k"] = {
            "leaves": stats(big_tree).leaves,
            "nodes": len(big_tree.nodes),
            "default_mode": mode_chosen,
            "generate_seconds": gen_s,
            "compile_seconds": compile_s,
            "object_bytes": size,
        }

    goals: dict[str, Any] = {}
    print()
    for case in ("sk4", "sk10", "sk20", "chain500"):
        by = {r["implementation"]: r["ns_per_call"] for r in rows if r["case"] == case}
        fastest_peer = min(by[k] for k in PEERS if math.isfinite(by.get(k, math.nan)))
        ours_auto = next(v for k, v in by.items() if k.startswith("ours C auto ("))
        ours_best = min(v for k, v in by.items() if k.startswith("ours C") and "no domain" not in k)
        ratio = ours_auto / fastest_peer
        goals[f"{case}_within_{TARGET_RATIO}x_of_fastest_peer"] = {
            "ours_auto_ns": ours_auto,
            "ours_best_mode_ns": ours_best,
            "fastest_peer_ns": fastest_peer,
            "ratio_auto": ratio,
            "ratio_best_mode": ours_best / fastest_peer,
            "met": ratio <= TARGET_RATIO,
        }
        print(
            f"goal {case}: ours (auto, domain check on) {ours_auto:.1f} ns vs fastest peer "
            f"{fastest_peer:.1f} ns: {ratio:.2f}x (best mode {ours_best / fastest_peer:.2f}x)"
            f" -> {'met' if ratio <= TARGET_RATIO else 'NOT met'}"
        )
    met = trees["big200k"]["compile_seconds"] <= COMPILE_SECONDS
    goals["big200k_compiles_by_default_within_30s"] = {
        "seconds": trees["big200k"]["compile_seconds"],
        "met": met,
    }
    print(
        f"goal big200k: default compile {trees['big200k']['compile_seconds']:.1f} s -> "
        f"{'met' if met else 'NOT met'}"
    )
    gcc = subprocess.run([GCC, "--version"], capture_output=True, text=True).stdout
    versions = {}
    for name in ("m2cgen", "tl2cgen", "emlearn", "sklearn"):
        try:
            versions[name] = __import__(name).__version__
        except (ImportError, AttributeError):
            versions[name] = None
    result = {
        "benchmark": "codegen",
        "quick": args.quick,
        "note": "machine possibly shared with other work: compare ratios within one run",
        "settings": {
            "c_calls_per_run": calls,
            "c_runs": runs,
            "rows": ROWS,
            "cflags": CFLAGS,
            "python_repeats": repeats,
            "python_min_run_seconds": min_run,
            "timer": "C: clock_gettime median of runs; Python: perf_counter median",
        },
        "environment": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            **versions,
            "gcc": gcc.splitlines()[0] if gcc else None,
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "load_average": os.getloadavg(),
        },
        "trees": trees,
        "goals": goals,
        "results": rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            result,
            indent=2,
            default=lambda v: None if isinstance(v, float) and not math.isfinite(v) else v,
        )
        + "\n"
    )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
