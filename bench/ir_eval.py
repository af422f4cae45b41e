"""Batch evaluation throughput (inputs/s) of the reference evaluator ``icct.ir.evaluate``.

Cases, each timed against scikit-learn's ``predict`` in the same run:

- ``icct16-linear``: an ICCT-shaped tree built with the IR model classes: complete depth 4
  (16 leaves, heap order), 12 inputs, 2 outputs with ``tanh_affine`` transforms, every leaf
  output linear in 2 distinct features. No scikit-learn tree has linear leaves, so the
  reference is ``predict`` on a same-shaped constant-leaf depth-4 ``DecisionTreeRegressor``
  (12 features, 2 outputs).
- ``icct16-raw``: the same tree timed with ``raw=True`` (leaf values before the transform),
  which shows what the exact per-element C-library ``tanh`` of the deployed outputs costs.
- ``depth4-const``: that reference tree itself, imported with ``from_sklearn`` (same tree on
  both sides).
- ``depth12-tree``: a depth-12 ``DecisionTreeRegressor`` (200k samples, 10 features)
  imported with ``from_sklearn``, against ``predict`` on the same tree.

Batch sizes 1 (per-call latency), 1k, 10k and 100k. Each number is the median of several
timed runs (``time.perf_counter``) after a warm-up; a run repeats the call enough times to
last at least a few milliseconds. ``ratio`` is sklearn time / icct time (above 1: the IR
evaluator is faster). Before timing, the IR outputs are checked against scikit-learn (and the
linear-leaf tree against a scalar re-implementation) on the benchmark batch.

Run from the repository root::

    .venv/bin/python bench/ir_eval.py            # full run, writes bench/results/ir_eval.json
    .venv/bin/python bench/ir_eval.py --quick    # smaller training set, fewer runs
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
import sklearn
from benchlib import icct_tree, seconds_per_call
from sklearn.tree import DecisionTreeRegressor

from icct.ir import (
    Policy,
    Split,
    evaluate,
    from_sklearn,
    stats,
)

RESULTS = Path(__file__).resolve().parent / "results" / "ir_eval.json"
BATCHES = (1, 1_000, 10_000, 100_000)


def scalar_eval(policy: Policy, x: np.ndarray) -> list[float]:
    """Deployed outputs of one input, one float at a time (independent of the evaluator)."""
    node = policy.nodes[0]
    while isinstance(node, Split):
        v = float(x[node.feature])
        holds = v <= node.threshold if node.op == "<=" else v < node.threshold
        node = policy.nodes[node.true if holds else node.false]
    ys = []
    for out, lin in zip(policy.outputs, node.outputs, strict=True):
        u = lin.bias
        for term in lin.terms:
            u += term.coef * float(x[term.feature])
        low, high = out.transform.low, out.transform.high
        ys.append(low + (0.5 * (math.tanh(u) + 1.0)) * (high - low))
    return ys


def fit_trees(
    rng: np.random.Generator, n_big: int
) -> tuple[DecisionTreeRegressor, DecisionTreeRegressor]:
    """The constant-leaf depth-4 reference (12 features, 2 outputs) and the depth-12 tree."""
    Xs = rng.normal(size=(4000, 12))
    small = DecisionTreeRegressor(max_depth=4, random_state=0).fit(Xs, rng.normal(size=(4000, 2)))
    Xb = rng.uniform(-1.0, 1.0, size=(n_big, 10))
    yb = np.sin(3 * Xb[:, 0]) * Xb[:, 1] + Xb[:, 2] ** 2 + 0.1 * rng.normal(size=n_big)
    big = DecisionTreeRegressor(max_depth=12, random_state=0).fit(Xb, yb)
    return small, big


def sanity(
    cases: dict[str, tuple[Policy, Any, int]], rng: np.random.Generator, batch: int
) -> dict[str, str]:
    """Check IR outputs against scikit-learn / the scalar evaluator on the benchmark batch."""
    report = {}
    for name, (policy, est, n_in) in cases.items():
        X = rng.normal(size=(batch, n_in))
        got = evaluate(policy, X)
        if est is None:
            rows = min(batch, 2000)
            ref = np.array([scalar_eval(policy, x) for x in X[:rows]])
            diff = float(np.max(np.abs(got[:rows] - ref)))
            ok = diff <= 1e-12
            report[name] = (
                f"{'OK' if ok else 'MISMATCH'}: max |IR - scalar| = {diff:.3g} on {rows} rows"
            )
        else:
            ref = est.predict(X).reshape(batch, -1)
            differ = int((got != ref).any(axis=1).sum())
            report[name] = (
                "OK: IR == sklearn predict exactly"
                if differ == 0
                else f"MISMATCH: {differ} rows differ from sklearn predict"
            ) + f" on {batch} rows"
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="smaller training set, fewer and shorter runs"
    )
    parser.add_argument("--out", type=Path, default=RESULTS, help="JSON results file")
    args = parser.parse_args(argv)

    repeats, min_run = (3, 0.005) if args.quick else (7, 0.05)
    n_big = 20_000 if args.quick else 200_000
    rng = np.random.default_rng(12345)

    t0 = time.perf_counter()
    small, big = fit_trees(rng, n_big)
    fit_seconds = time.perf_counter() - t0
    linear = icct_tree(rng)
    const_ir, big_ir = from_sklearn(small), from_sklearn(big)

    # case -> (IR policy, sklearn estimator timed as the reference, inputs, IR checked
    # against, raw: time the leaf values before the transform)
    Case = tuple[Policy, DecisionTreeRegressor, int, DecisionTreeRegressor | None, bool]
    cases: dict[str, Case] = {
        "icct16-linear": (linear, small, 12, None, False),
        "icct16-raw": (linear, small, 12, None, True),
        "depth4-const": (const_ir, small, 12, small, False),
        "depth12-tree": (big_ir, big, 10, big, False),
    }
    checks = sanity(
        {k: (p, chk, n) for k, (p, _, n, chk, raw) in cases.items() if not raw}, rng, max(BATCHES)
    )
    for name, line in checks.items():
        print(f"sanity {name}: {line}")

    trees = {}
    for name, (policy, est, n_in, _, _) in cases.items():
        s = stats(policy)
        trees[name] = {
            "ir_depth": s.depth,
            "ir_leaves": s.leaves,
            "inputs": n_in,
            "sklearn_reference_depth": int(est.get_depth()),
            "sklearn_reference_leaves": int(est.get_n_leaves()),
        }

    rows = []
    header = f"{'case':<15}{'batch':>8}{'icct inputs/s':>16}{'sklearn inputs/s':>18}{'ratio':>8}"
    print()
    print(header)
    print("-" * len(header))
    for name, (policy, est, n_in, _, raw) in cases.items():
        for batch in BATCHES:
            X = rng.normal(size=(batch, n_in))
            t_icct = seconds_per_call(
                lambda p=policy, X=X, r=raw: evaluate(p, X, raw=r), repeats, min_run
            )
            t_sk = seconds_per_call(lambda e=est, X=X: e.predict(X), repeats, min_run)
            row = {
                "case": name,
                "batch": batch,
                "icct_inputs_per_s": batch / t_icct,
                "sklearn_inputs_per_s": batch / t_sk,
                "icct_seconds_per_call": t_icct,
                "sklearn_seconds_per_call": t_sk,
                "ratio_sklearn_over_icct_time": t_sk / t_icct,
            }
            rows.append(row)
            print(
                f"{name:<15}{batch:>8}{row['icct_inputs_per_s']:>16,.0f}"
                f"{row['sklearn_inputs_per_s']:>18,.0f}{row['ratio_sklearn_over_icct_time']:>8.2f}"
            )

    result = {
        "benchmark": "ir_eval",
        "quick": args.quick,
        "settings": {
            "repeats": repeats,
            "min_run_seconds": min_run,
            "batches": list(BATCHES),
            "depth12_training_samples": n_big,
            "fit_seconds": fit_seconds,
            "timer": "time.perf_counter, median of runs after warm-up",
        },
        "environment": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "sklearn": sklearn.__version__,
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
        },
        "trees": trees,
        "sanity": checks,
        "results": rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
