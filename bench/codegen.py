"""Nanoseconds per call of generated controllers (``export.generate_c/generate_python``).

Cases, all timed in one run on the same pre-generated random inputs:

- ``icct16``: an ICCT-shaped tree (``benchlib.icct_tree``: complete depth 4, 16 leaves, 12
  inputs declared on [-4, 4], 2 ``tanh_affine`` outputs, every leaf output linear in 2
  features). Generated C (double and float, nested and table), generated Python (nested and
  table), and the reference evaluator ``icct.ir.evaluate`` per row (one call per input) and
  batched (one call on 10k rows, divided by 10k).
- ``const16``: a depth-4 ``DecisionTreeRegressor`` (16 constant leaves, 12 features),
  imported with ``from_sklearn``: our generated C (double, nested and table) against
  m2cgen's C for the same sklearn tree (m2cgen cannot express linear leaves).

C is timed by a harness loop compiled with ``gcc -O2 -std=c99`` (the generated code in its
own translation unit, as a user links it): each run calls ``<prefix>_eval`` on every input
row (4096 rows, repeated), and the number is the median over runs of elapsed/calls
(``clock_gettime(CLOCK_MONOTONIC)``). Python numbers use ``time.perf_counter`` (median of
runs after a warm-up). Before timing, every C and Python result is checked against the
reference (bit-exact for double and Python, the stated tolerance scale for float) and
m2cgen's against ``predict``.

When torch is installed, the crisp ``icct.models.ICCT`` module that ``from_policy`` loads
from ``icct16`` (float64) is timed too, one row per call and batched; its output is the leaf
value before the transform, checked against ``evaluate(..., raw=True)``.

Run from the repository root::

    .venv/bin/python bench/codegen.py            # writes bench/results/codegen.json
    .venv/bin/python bench/codegen.py --quick    # fewer calls and runs
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import shutil
import statistics
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import m2cgen
import numpy as np
from benchlib import icct_tree, seconds_per_call
from sklearn.tree import DecisionTreeRegressor

from export import generate_c, generate_python
from icct.ir import Policy, evaluate, from_sklearn, stats

RESULTS = Path(__file__).resolve().parent / "results" / "codegen.json"
ROWS = 4096
CFLAGS = ["-O2", "-std=c99"]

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
    {t} *x, y[{n_out}];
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
        fwrite(y, sizeof({t}), {n_out}, f);
    }}
    fclose(f);
    for (run = 0; run < runs; ++run) {{
        double t0 = now(), t1;
        for (k = 0; k < reps; ++k)
            for (r = 0; r < rows; ++r) {{
                {call}
                sink += y[0];
            }}
        t1 = now();
        printf("%.6f\\n", 1e9 * (t1 - t0) / (double)(reps * rows));
    }}
    fprintf(stderr, "%g %d\\n", sink, st);
    free(x);
    return 0;
}}
"""


def const_tree(rng: np.random.Generator) -> DecisionTreeRegressor:
    X = rng.normal(size=(20_000, 12))
    y = X[:, 0] - 2.0 * np.sin(X[:, 1]) + 0.5 * X[:, 2] * X[:, 3] + 0.1 * rng.normal(size=20_000)
    return DecisionTreeRegressor(max_depth=4, random_state=0).fit(X, y)


def time_c(workdir: Path, name: str, sources: dict[str, str], include: str, call: str,
           dtype: str, n_out: int, X: np.ndarray, calls: int, runs: int,
           ) -> tuple[float, np.ndarray]:
    """Median ns per call of ``call`` and the outputs of one pass over ``X``."""
    d = workdir / name
    d.mkdir()
    for fname, text in sources.items():
        (d / fname).write_text(text)
    (d / "harness.c").write_text(HARNESS.format(include=include, t=dtype, n_in=X.shape[1],
                                                n_out=n_out, call=call))
    cfiles = [str(d / f) for f in sources if f.endswith(".c")]
    subprocess.run([shutil.which("gcc") or "gcc", *CFLAGS, "-o", str(d / "run"),
                    str(d / "harness.c"), *cfiles, "-lm"], check=True)
    np_type = np.float32 if dtype == "float" else np.float64
    (d / "in.bin").write_bytes(np.ascontiguousarray(X, dtype=np_type).tobytes())
    reps = max(1, calls // len(X))
    out = subprocess.run([str(d / "run"), str(d / "in.bin"), str(len(X)), str(reps),
                          str(runs), str(d / "out.bin")], capture_output=True, text=True,
                         check=True).stdout
    ns = statistics.median(float(line) for line in out.split())
    values = np.frombuffer((d / "out.bin").read_bytes(), dtype=np_type).reshape(len(X), n_out)
    return ns, values


def load_module(path: Path, name: str) -> Any:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def ours(workdir: Path, policy: Policy, prefix: str, dtype: str, mode: str, X: np.ndarray,
         calls: int, runs: int) -> tuple[float, str]:
    files = generate_c(policy, prefix=prefix, dtype=dtype, mode=mode)
    ns, got = time_c(workdir, prefix, files, f'#include "{prefix}.h"',
                     f"st += {prefix}_eval(x + r * {X.shape[1]}, y);", dtype,
                     len(policy.outputs), X, calls, runs)
    want = evaluate(policy, X.astype(np.float32).astype(np.float64) if dtype == "float" else X)
    if dtype == "double":
        assert np.array_equal(got, want), f"{prefix}: generated C differs from the reference"
        check = "bit-identical to the reference"
    else:
        err = float(np.max(np.abs(got - want)))
        assert err < 1e-5, f"{prefix}: float variant off by {err}"
        check = f"max |float - reference| = {err:.2e}"
    return ns, check


def time_torch(policy: Policy, X: np.ndarray, big: np.ndarray, repeats: int, min_run: float,
               add: Any) -> str:
    """Time the crisp torch module of ``policy`` (float64, no grad) when torch is present."""
    try:
        import torch

        from icct.models import from_policy
    except ImportError:
        return "not timed: torch is not installed"
    model = from_policy(policy, dtype=torch.float64).eval()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one small row per call: threads only add hand-off cost
    xs, batch = torch.from_numpy(np.ascontiguousarray(X)), torch.from_numpy(big)
    with torch.no_grad():
        err = float(np.max(np.abs(model(xs).numpy() - evaluate(policy, X, raw=True))))
        check = f"max |leaf value - reference raw| = {err:.1e}"
        rows = [xs[i:i + 1] for i in range(1000)]
        it = iter(range(10**12))
        t = seconds_per_call(lambda: model(rows[next(it) % 1000]), repeats, min_run)
        add("icct16", "torch ICCT module, one row per call", t * 1e9, check)
        t = seconds_per_call(lambda: model(batch), repeats, min_run) / len(big)
        add("icct16", "torch ICCT module, 10k-row batch", t * 1e9, check)
    torch.set_num_threads(threads)
    return (f"timed (torch {torch.__version__}, crisp module from from_policy, float64, "
            "one thread)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer calls and runs")
    parser.add_argument("--out", type=Path, default=RESULTS, help="JSON results file")
    args = parser.parse_args(argv)
    calls, runs = (400_000, 5) if args.quick else (4_000_000, 9)
    repeats, min_run = (3, 0.02) if args.quick else (7, 0.1)
    rng = np.random.default_rng(2024)
    icct = icct_tree(rng, bound=4.0)
    tree = const_tree(rng)
    const = from_sklearn(tree)
    X = rng.normal(size=(ROWS, 12))
    rows: list[dict[str, Any]] = []

    def add(case: str, impl: str, ns: float, check: str) -> None:
        rows.append({"case": case, "implementation": impl, "ns_per_call": ns, "check": check})
        print(f"{case:<9}{impl:<34}{ns:>12.1f}   {check}")

    print(f"{'case':<9}{'implementation':<34}{'ns/call':>12}   check")
    print("-" * 96)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for dtype in ("double", "float"):
            for mode in ("nested", "table"):
                ns, check = ours(work, icct, f"icct_{dtype}_{mode}", dtype, mode, X, calls, runs)
                add("icct16", f"generated C {dtype} {mode}", ns, check)
        for mode in ("nested", "table"):
            ((fname, text),) = generate_python(icct, prefix=f"gen_{mode}", mode=mode).items()
            (work / fname).write_text(text)
            mod = load_module(work / fname, f"bench_gen_{mode}")
            rows_list = X[:1000].tolist()
            assert all(mod.evaluate(x)[1] == list(evaluate(icct, x)) for x in rows_list[:200])
            it = iter(range(10**12))
            t = seconds_per_call(lambda m=mod, xs=rows_list, i=it: m.evaluate(xs[next(i) % 1000]),
                                 repeats, min_run)
            add("icct16", f"generated Python {mode}", t * 1e9, "bit-identical (200 rows)")
        t = seconds_per_call(lambda: evaluate(icct, X[0]), repeats, min_run)
        add("icct16", "reference evaluate, one row per call", t * 1e9, "(the reference)")
        big = rng.normal(size=(10_000, 12))
        t = seconds_per_call(lambda: evaluate(icct, big), repeats, min_run) / len(big)
        add("icct16", "reference evaluate, 10k-row batch", t * 1e9, "(the reference)")
        torch_note = time_torch(icct, X, big, repeats, min_run, add)
        for mode in ("nested", "table"):
            ns, check = ours(work, const, f"const_{mode}", "double", mode, X, calls, runs)
            add("const16", f"generated C double {mode}", ns, check)
        code = m2cgen.export_to_c(tree)
        ns, got = time_c(work, "m2cgen", {"m2cgen_tree.c": code},
                         "double score(double * input);",
                         "y[0] = score(x + r * 12);", "double", 1, X, calls, runs)
        assert np.allclose(got[:, 0], tree.predict(X), rtol=1e-12, atol=1e-12)
        add("const16", "m2cgen C (same sklearn tree)", ns, "equal to sklearn predict")
    by = {(r["case"], r["implementation"]): r["ns_per_call"] for r in rows}
    best_c = min(by[("icct16", f"generated C double {m}")] for m in ("nested", "table"))
    m2c = by[("const16", "m2cgen C (same sklearn tree)")]
    ours_const = min(by[("const16", f"generated C double {m}")] for m in ("nested", "table"))
    goals = {"icct16_c_double_under_20ns": best_c < 20.0,
             "const16_at_least_as_fast_as_m2cgen": ours_const <= m2c}
    print(f"\ngoal: generated C (double, best mode) under 20 ns/call on icct16: "
          f"{best_c:.1f} ns -> {'met' if goals['icct16_c_double_under_20ns'] else 'NOT met'}")
    print(f"goal: at least as fast as m2cgen on const16: {ours_const:.1f} vs {m2c:.1f} ns -> "
          f"{'met' if goals['const16_at_least_as_fast_as_m2cgen'] else 'NOT met'}")
    print(f"torch: {torch_note}")
    gcc = subprocess.run([shutil.which("gcc") or "gcc", "--version"], capture_output=True,
                         text=True).stdout.splitlines()[0]
    result = {
        "benchmark": "codegen",
        "quick": args.quick,
        "settings": {"c_calls_per_run": calls, "c_runs": runs, "rows": ROWS, "cflags": CFLAGS,
                     "python_repeats": repeats, "python_min_run_seconds": min_run,
                     "timer": "C: clock_gettime median of runs; Python: perf_counter median"},
        "environment": {"python": platform.python_version(), "numpy": np.__version__,
                        "m2cgen": m2cgen.__version__, "gcc": gcc,
                        "platform": platform.platform(), "cpus": os.cpu_count()},
        "trees": {"icct16": {"depth": stats(icct).depth, "leaves": stats(icct).leaves},
                  "const16": {"depth": stats(const).depth, "leaves": stats(const).leaves}},
        "goals": goals,
        "torch": torch_note,
        "results": rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
