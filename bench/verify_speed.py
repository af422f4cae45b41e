"""Speed of the analyses in ``verify`` against solver baselines measured in the same run.

Trees: ICCT-shaped (``benchlib.icct_tree``): complete, 12 inputs on [-3, 3], 2 outputs with
tanh_affine transforms, leaf outputs linear in 2 features; 16, 64, 256 and 1,024 leaves.
Queries, each answered by ours and by a baseline, answers checked to agree:

- ``output_range`` of both outputs over the domain, vs z3 ``Optimize`` (maximize and
  minimize each output's exact leaf value on the same If-then-else encoding ``verify.smt``
  uses; the transform is monotone, so the optimum leaf value gives the output's bound).
- L∞ ``min_perturbation`` of ``throttle`` out of [-0.5, 0.5] from random points, vs an LP
  per leaf and direction with cvxpy (min t s.t. |x − x0| <= t, x in the leaf box, leaf value
  past the bound), and vs a z3 binary search on the radius (30 halvings, ~1e-9 relative).
- ``min_perturbation_batch`` throughput (points/s), the growth from 16 to 1,024 leaves.
- ``check`` of a box-shaped property by leaf boxes vs the same property by z3.
- on a constant-leaf scikit-learn tree: ``output_range`` vs dtai-veritas's bound search.

Every number is a median of several timed runs after a warm-up (``benchlib.seconds_per_call``).
The baselines are slow, so they run on a few points; ratios are baseline time / our time.

Run from the repository root::

    .venv/bin/python bench/verify_speed.py            # writes bench/results/verify.json
    .venv/bin/python bench/verify_speed.py --quick
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from fractions import Fraction
from pathlib import Path
from typing import Any

import cvxpy as cp
import numpy as np
import z3
from benchlib import icct_tree, seconds_per_call

from icct.ir import Policy, from_sklearn, leaf_boxes, stats
from verify import (
    check,
    loads_properties,
    min_perturbation,
    min_perturbation_batch,
    output_range,
)
from verify.expressions import nnf, parse
from verify.rounding import first_above, last_below
from verify.smt import Encoding

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "verify.json"
ALLOWED = (-0.5, 0.5)
DEPTHS = (4, 6, 8, 10)


def z3_output_range(policy: Policy) -> list[tuple[float, float]]:
    """Min and max of each output's exact leaf value over the domain, by z3 Optimize."""
    from icct.ir import domain_box

    out = []
    for j in range(len(policy.outputs)):
        bounds = []
        for maximize in (False, True):
            enc = Encoding(policy, domain_box(policy))
            value, _ = enc.leaf_value(j)
            opt = z3.Optimize()
            opt.add(*enc.constraints)
            handle = opt.maximize(value) if maximize else opt.minimize(value)
            assert opt.check() == z3.sat
            v = handle.value()
            bounds.append(float(Fraction(v.numerator_as_long(), v.denominator_as_long())))
        out.append((bounds[0], bounds[1]))
    return out


def leaf_value_range(policy: Policy, j: int) -> tuple[float, float]:
    """Our output_range's witnesses, mapped back to the leaf value (raw, before tanh)."""
    from icct.ir import evaluate

    r = output_range(policy)[j]
    return (
        float(evaluate(policy, r.min.witness, raw=True)[j]),
        float(evaluate(policy, r.max.witness, raw=True)[j]),
    )


def cvxpy_linf(policy: Policy, x0: np.ndarray, j: int) -> tuple[float, int]:
    """L∞ minimal perturbation by one LP per leaf and direction; (radius, LPs solved)."""
    t_out = policy.outputs[j].transform
    above, below = first_above(t_out, ALLOWED[1]), last_below(t_out, ALLOWED[0])
    best, solved = np.inf, 0
    for node_id, box in leaf_boxes(policy).items():
        lo, hi = np.array([iv.float_bounds() for iv in box]).T
        leaf = policy.nodes[node_id].outputs[j]
        c = np.zeros(len(x0))
        for term in leaf.terms:
            c[term.feature] = term.coef
        for sign, threshold in ((1.0, above), (-1.0, below)):
            if threshold is None:
                continue
            x, t = cp.Variable(len(x0)), cp.Variable()
            cons = [
                x - x0 <= t,
                x0 - x <= t,
                x >= lo,
                x <= hi,
                sign * (c @ x + leaf.bias) >= sign * threshold,
            ]
            prob = cp.Problem(cp.Minimize(t), cons)
            prob.solve()
            solved += 1
            if prob.status == cp.OPTIMAL:
                best = min(best, float(t.value))
    return best, solved


def z3_linf(policy: Policy, x0: np.ndarray, j: int, steps: int = 30) -> tuple[float, int]:
    """L∞ minimal perturbation by binary search on the radius, one z3 check per step."""
    from icct.ir import domain_box

    name = policy.outputs[j].name
    guarantee = nnf(parse(policy, f"{ALLOWED[0]} <= {name} <= {ALLOWED[1]}"), True)
    enc = Encoding(policy, domain_box(policy))
    goal = enc.formula(guarantee)
    r = z3.Real("r")
    solver = z3.Solver()
    solver.add(*enc.constraints, goal, r >= 0)
    for i, xi in enumerate(enc.x):
        solver.add(xi - float(x0[i]) <= r, float(x0[i]) - xi <= r)
    lo, hi = 0.0, 6.0  # the domain's L∞ diameter
    solver.push()
    solver.add(r <= hi)
    if solver.check() != z3.sat:
        return np.inf, 1
    solver.pop()
    checks = 1
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        solver.push()
        solver.add(r <= mid)
        checks += 1
        if solver.check() == z3.sat:
            hi = mid
        else:
            lo = mid
        solver.pop()
    return hi, checks


def veritas_case(rng: np.random.Generator, repeats: int, min_run: float) -> dict[str, Any]:
    """Our output_range vs veritas's best-first bound search on a constant-leaf sklearn tree.

    Box ends are float32 values (inputs scikit-learn and the IR route identically) given to
    veritas as half-open [lo, nextafter(hi)) reals, the same doubles as our closed box."""
    try:
        import veritas
        from sklearn.tree import DecisionTreeRegressor
    except ImportError as exc:
        return {"skipped": f"not installed: {exc}"}
    n = 8
    X = rng.uniform(-3, 3, size=(20_000, n)).astype(np.float32).astype(np.float64)
    y = np.sin(X[:, 0]) + X[:, 1] * X[:, 2] + 0.1 * rng.normal(size=len(X))
    est = DecisionTreeRegressor(max_depth=10, random_state=0).fit(X, y)
    policy = from_sklearn(est)
    at = veritas.get_addtree(est, silent=True)
    rows = []
    for _ in range(5):
        lo = rng.uniform(-3, 0, size=n).astype(np.float32).astype(np.float64)
        hi = (lo + rng.uniform(0.5, 3, size=n)).astype(np.float32).astype(np.float64)
        box = {
            inp.name: (float(a), float(b)) for inp, a, b in zip(policy.inputs, lo, hi, strict=True)
        }
        vbox = {
            f: veritas.Interval(float(lo[f]), float(np.nextafter(hi[f], np.inf)))
            for f in range(n)
            if f <= at.get_maximum_feat_id()
        }

        def run_veritas(vbox: dict[int, Any] = vbox) -> tuple[float, float]:
            out = []
            for h in (veritas.HeuristicType.MIN_OUTPUT, veritas.HeuristicType.MAX_OUTPUT):
                search = veritas.Config(h).get_search(at, vbox)
                while not search.is_optimal():
                    search.steps(100)
                out.append(search.get_solution(0).output)
            return out[0], out[1]

        ours = output_range(policy, box)[0]
        got = run_veritas()
        t_ours = seconds_per_call(lambda b=box: output_range(policy, b), repeats, min_run)
        t_ver = seconds_per_call(run_veritas, repeats, min_run)
        agree = bool(np.allclose([ours.min.value, ours.max.value], got, rtol=0, atol=1e-12))
        rows.append(
            {
                "ours": [ours.min.value, ours.max.value],
                "veritas": list(got),
                "agree_1e-12": agree,
                "ours_seconds": t_ours,
                "veritas_seconds": t_ver,
            }
        )
    return {
        "tree_leaves": stats(policy).leaves,
        "boxes": rows,
        "all_agree": all(r["agree_1e-12"] for r in rows),
        "median_ratio_veritas_over_ours": float(
            np.median([r["veritas_seconds"] / r["ours_seconds"] for r in rows])
        ),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer points and runs")
    parser.add_argument("--out", type=Path, default=RESULTS, help="JSON results file")
    args = parser.parse_args(argv)
    repeats, min_run = (3, 0.01) if args.quick else (5, 0.05)
    n_baseline = 3 if args.quick else 10
    batch = 5_000 if args.quick else 20_000
    rng = np.random.default_rng(2024)
    trees = {2**d: icct_tree(rng, depth=d, bound=3.0) for d in DEPTHS}
    result: dict[str, Any] = {
        "benchmark": "verify",
        "quick": args.quick,
        "settings": {
            "repeats": repeats,
            "min_run_seconds": min_run,
            "allowed": ALLOWED,
            "batch": batch,
            "baseline_points": n_baseline,
        },
    }

    print("output_range (both outputs, whole domain) vs z3 Optimize")
    print(f"{'leaves':>7}{'ours ms':>10}{'z3 ms':>10}{'ratio':>9}  agree")
    ranges = []
    for leaves, policy in trees.items():
        t_ours = seconds_per_call(lambda p=policy: output_range(p), repeats, min_run)
        start = time.perf_counter()
        z3_answer = z3_output_range(policy) if leaves <= 64 else None  # 256: minutes
        t_z3 = time.perf_counter() - start if z3_answer else None
        agree = None
        if z3_answer:
            agree = all(
                np.allclose(leaf_value_range(policy, j), z3_answer[j], rtol=1e-12, atol=1e-12)
                for j in range(2)
            )
        ranges.append(
            {"leaves": leaves, "ours_seconds": t_ours, "z3_seconds": t_z3, "agree": agree}
        )
        ratio = f"{t_z3 / t_ours:9.0f}" if t_z3 else f"{'-':>9}"
        z3_ms = f"{t_z3 * 1e3:10.1f}" if t_z3 else f"{'-':>10}"
        print(f"{leaves:>7}{t_ours * 1e3:10.3f}{z3_ms}{ratio}  {agree}")
    result["output_range"] = ranges

    print("\nL∞ min_perturbation of throttle out of [-0.5, 0.5], single points (16 leaves)")
    policy = trees[16]
    X = rng.uniform(-3, 3, size=(n_baseline, 12))
    singles = []
    for x in X:
        ours = min_perturbation(policy, x, "throttle", ALLOWED)
        t_ours = seconds_per_call(
            lambda x=x: min_perturbation(policy, x, "throttle", ALLOWED), repeats, min_run
        )
        start = time.perf_counter()
        lp_radius, lps = cvxpy_linf(policy, x, 0)
        t_lp = time.perf_counter() - start
        start = time.perf_counter()
        z3_radius, checks = z3_linf(policy, x, 0)
        t_z3 = time.perf_counter() - start
        r = np.inf if ours.radius is None else ours.radius
        singles.append(
            {
                "ours": r,
                "cvxpy": lp_radius,
                "z3": z3_radius,
                "agree_cvxpy_1e-6": bool(np.isclose(r, lp_radius, rtol=1e-6, atol=1e-7)),
                "agree_z3_1e-6": bool(np.isclose(r, z3_radius, rtol=1e-6, atol=1e-7)),
                "ours_seconds": t_ours,
                "cvxpy_seconds": t_lp,
                "cvxpy_lps": lps,
                "z3_seconds": t_z3,
                "z3_checks": checks,
            }
        )
    med = {
        k: float(np.median([s[k] for s in singles]))
        for k in ("ours_seconds", "cvxpy_seconds", "z3_seconds")
    }
    result["min_perturbation_single"] = {
        "points": singles,
        "median": med,
        "ratio_cvxpy_over_ours": med["cvxpy_seconds"] / med["ours_seconds"],
        "ratio_z3_over_ours": med["z3_seconds"] / med["ours_seconds"],
    }
    print(
        f"  ours {med['ours_seconds'] * 1e3:.2f} ms, cvxpy per leaf "
        f"{med['cvxpy_seconds'] * 1e3:.0f} ms ({med['cvxpy_seconds'] / med['ours_seconds']:.0f}"
        f"x), z3 binary search {med['z3_seconds'] * 1e3:.0f} ms "
        f"({med['z3_seconds'] / med['ours_seconds']:.0f}x); agree with cvxpy: "
        f"{all(s['agree_cvxpy_1e-6'] for s in singles)}, with z3: "
        f"{all(s['agree_z3_1e-6'] for s in singles)}"
    )

    print("\nmin_perturbation_batch (L∞) throughput")
    print(f"{'leaves':>7}{'points':>8}{'points/s':>12}{'us/point':>10}{'ns/(node*input)':>17}")
    batches = []
    for leaves, policy in trees.items():
        n = batch if leaves <= 64 else max(500, batch // (leaves // 16))
        Xb = rng.uniform(-3, 3, size=(n, 12))
        t = seconds_per_call(
            lambda p=policy, X=Xb: min_perturbation_batch(p, X, "throttle", ALLOWED),
            max(1, repeats - 2),
            min_run,
        )
        nodes = len(policy.nodes)
        batches.append(
            {
                "leaves": leaves,
                "nodes": nodes,
                "points": n,
                "seconds": t,
                "points_per_s": n / t,
                "ns_per_point_node_input": t / n / nodes / 12 * 1e9,
            }
        )
        print(
            f"{leaves:>7}{n:>8}{n / t:>12,.0f}{t / n * 1e6:>10.1f}{t / n / nodes / 12 * 1e9:>17.2f}"
        )
    result["min_perturbation_batch"] = batches

    print("\ncheck: a box-shaped property, leaf boxes vs z3")
    text = (
        '[[property]]\nname = "bounded throttle near the origin"\n'
        'assume = "-1 <= s0 <= 1 and -1 <= s1 <= 1"\nguarantee = "throttle <= 0.999"\n'
    )
    checks_rows = []
    for leaves, policy in trees.items():
        props = loads_properties(policy, text)
        t_box = seconds_per_call(lambda p=policy, ps=props: check(p, ps), repeats, min_run)
        start = time.perf_counter()
        smt = check(policy, props, method="smt")[0]
        t_smt = time.perf_counter() - start
        box = check(policy, props)[0]
        checks_rows.append(
            {
                "leaves": leaves,
                "box_seconds": t_box,
                "smt_seconds": t_smt,
                "box_status": box.status,
                "smt_status": smt.status,
                "agree": box.status == smt.status,
            }
        )
        print(
            f"{leaves:>7} leaves: box {t_box * 1e3:8.2f} ms ({box.status}), z3 "
            f"{t_smt * 1e3:8.1f} ms ({smt.status}), ratio {t_smt / t_box:.0f}"
        )
    result["check"] = checks_rows

    print("\noutput_range vs dtai-veritas on a constant-leaf sklearn tree (depth 10)")
    result["veritas"] = ver = veritas_case(rng, repeats, min_run)
    if "skipped" in ver:
        print(f"  skipped: {ver['skipped']}")
    else:
        print(
            f"  {ver['tree_leaves']} leaves, {len(ver['boxes'])} boxes: all agree "
            f"{ver['all_agree']}, veritas/ours time {ver['median_ratio_veritas_over_ours']:.2f}"
        )

    result["environment"] = {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "z3": z3.get_version_string(),
        "cvxpy": cp.__version__,
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2, default=float) + "\n")
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
