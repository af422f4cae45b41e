"""Speed of the leaf-array analyses (``verify.output_ranges``, ``output_range``,
``min_perturbation_batch``) and of the command line, side by side with references in the
same run:

- a plain numpy reference doing the same arithmetic on the same leaf arrays (which leaves
  meet a box, the extreme leaf value over them; the L∞ distance from each point to each
  leaf box and its minimum over the leaves that leave the range), without the exact
  confirmation, the witnesses and the replay ours adds;
- dtai-veritas's bound search where it applies (constant-leaf trees), and one
  ``min_perturbation`` call per point against the batch;
- for the command line: Python's own start-up, ``json.loads`` of the big file (no checks)
  against ``icct.ir.load`` (every check), the load in a fresh interpreter (the issue's
  "the 100k-leaf file in ≤ 1 s end to end"), and ``icct info``/``icct bounds`` end to end
  (``info`` also walks the tree for its reachable leaves).

Trees: scikit-learn regression trees (10 inputs) with about 1k, 10k and 100k leaves
(constant leaves, unbounded domains, as ``from_sklearn`` gives them), and a 16-leaf one for
the per-query floor next to the ICCT-shaped 16-leaf tree of ``benchlib``. The results are
a table, ``bench/results/leaf_arrays.json`` and a log-log plot of how each cost grows with
leaves and with points (``bench/results/leaf_arrays.png``).

Every number is a median of several timed runs after a warm-up (``benchlib``). The machine
may be shared with other work: read the ratios measured in one run, not absolute times
across runs.

Run from the repository root::

    .venv/bin/python bench/leaf_arrays.py            # writes bench/results/leaf_arrays.*
    .venv/bin/python bench/leaf_arrays.py --quick
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from benchlib import icct_tree, seconds_per_call
from sklearn.tree import DecisionTreeRegressor

from icct.ir import Policy, dump, from_sklearn, load, stats
from verify import min_perturbation, min_perturbation_batch, output_range, output_ranges
from verify.regions import regions

HERE = Path(__file__).resolve().parent

RESULTS = HERE / "results" / "leaf_arrays.json"
ALLOWED = (-0.5, 0.5)
TARGET_RATIO = 2.0  # ours within 2x of the plain numpy reference
FLOOR_US = 50.0  # output_range on a 16-leaf tree
INFO_MS, BIG_LOAD_S, BIG_BOUNDS_S = 150.0, 1.0, 2.0


def sklearn_policy(rng: np.random.Generator, leaves: int) -> tuple[Policy, Any]:
    """A regression tree with ``leaves`` leaves on 10 inputs in [-1, 1], and the IR."""
    n = max(4 * leaves, 2000)
    X = rng.uniform(-1, 1, size=(n, 10))
    y = np.sin(3 * X[:, 0]) * X[:, 1] + X[:, 2] ** 2 + 0.1 * rng.normal(size=n)
    est = DecisionTreeRegressor(max_leaf_nodes=leaves, random_state=0).fit(X, y)
    return from_sklearn(est), est


def random_boxes(
    rng: np.random.Generator, policy: Policy, count: int, low: float, high: float, width: float
) -> list[dict[str, tuple[float, float]]]:
    """``count`` boxes with sides ``width`` inside [low, high] on every input."""
    boxes = []
    for _ in range(count):
        start = rng.uniform(low, high - width, len(policy.inputs))
        boxes.append(
            {
                inp.name: (float(a), float(a + width))
                for inp, a in zip(policy.inputs, start, strict=True)
            }
        )
    return boxes


# ---------------------------------------------------------------------------- references


def reference_bounds(
    lo: np.ndarray, hi: np.ndarray, value: np.ndarray, boxes: list[tuple[np.ndarray, np.ndarray]]
) -> list[tuple[float, float]]:
    """Min and max leaf value over the leaves meeting each box (constant leaves)."""
    out = []
    for blo, bhi in boxes:
        meet = ((lo <= bhi) & (hi >= blo)).all(axis=1)
        v = value[meet]
        out.append((float(v.min()), float(v.max())))
    return out


def reference_linf(
    lo: np.ndarray, hi: np.ndarray, bad: np.ndarray, X: np.ndarray, chunk: int = 1 << 21
) -> np.ndarray:
    """Per point: the L∞ distance to the nearest leaf box whose (constant) value leaves
    the range; inf when none does."""
    lo, hi = lo[bad], hi[bad]
    out = np.full(len(X), np.inf)
    if not len(lo):
        return out
    per = max(1, chunk // (len(lo) * X.shape[1]))
    for s in range(0, len(X), per):
        x = X[s : s + per, None, :]
        d = np.maximum(np.maximum(lo[None] - x, x - hi[None]), 0.0).max(axis=2)
        out[s : s + per] = d.min(axis=1)
    return out


def veritas_bounds(at: Any, box: dict[str, tuple[float, float]]) -> tuple[float, float]:
    """Min and max by veritas's best-first search; the closed box [a, b] of doubles given
    as its half-open reals [a, nextafter(b))."""
    import veritas

    vbox = {
        int(name[1:]): veritas.Interval(a, float(np.nextafter(b, np.inf)))
        for name, (a, b) in box.items()
        if int(name[1:]) <= at.get_maximum_feat_id()
    }
    out = []
    for h in (veritas.HeuristicType.MIN_OUTPUT, veritas.HeuristicType.MAX_OUTPUT):
        search = veritas.Config(h).get_search(at, vbox)
        while not search.is_optimal():
            search.steps(100)
        out.append(search.get_solution(0).output)
    return out[0], out[1]


def addtree(est: Any) -> Any:
    """veritas's tree of a scikit-learn estimator, or None without veritas."""
    try:
        import veritas
    except ImportError:
        return None
    return veritas.get_addtree(est, silent=True)


# ---------------------------------------------------------------------------- command line


def cli_seconds(argv: list[str], repeats: int, env: dict[str, str]) -> float:
    """Median wall seconds of one ``icct`` call in a fresh interpreter (bytecode cached)."""
    code = "import sys; from icct.cli import main; sys.exit(main(sys.argv[1:]))"
    return fresh_seconds(code, argv, repeats, env)


def fresh_seconds(code: str, argv: list[str], repeats: int, env: dict[str, str]) -> float:
    """Median wall seconds of ``python -c code argv...`` (bytecode cached): start-up,
    imports and the work, end to end."""
    cmd = [sys.executable, "-c", code, *argv]
    subprocess.run(cmd, env=env, capture_output=True, check=True)  # warm the bytecode cache
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run(cmd, env=env, capture_output=True, check=True)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer boxes, points and runs")
    parser.add_argument("--out", type=Path, default=RESULTS, help="JSON results file")
    args = parser.parse_args(argv)
    repeats, min_run = (3, 0.02) if args.quick else (5, 0.1)
    n_boxes, n_points = (10, 20) if args.quick else (20, 50)
    rng = np.random.default_rng(19)
    result: dict[str, Any] = {
        "benchmark": "leaf_arrays",
        "quick": args.quick,
        "note": "machine possibly shared: compare ratios within a run",
    }
    print("note: this machine may be shared with other work; read the ratios within this run")
    sizes = (1_000, 10_000) if args.quick else (1_000, 10_000, 100_000)
    fitted = {n: sklearn_policy(rng, n) for n in sizes}
    trees = {n: p for n, (p, _) in fitted.items()}

    print(
        "\nbox bounds (output_ranges, many boxes) and batched L∞ robustness, "
        "vs a plain numpy reference"
    )
    print(
        f"{'leaves':>8}{'bounds us/box':>15}{'ref':>9}{'ratio':>7}{'veritas':>9}"
        f"{'L∞ us/point':>13}{'ref':>9}{'ratio':>7}{'1-by-1':>9}{'batch gain':>11}"
    )
    scale_rows = []
    for n, policy in trees.items():
        dom = regions(policy)
        lo, hi, value = dom.lo, dom.hi, dom.bias[:, 0]
        boxes = random_boxes(rng, policy, n_boxes, -1.0, 1.0, 0.6)
        fboxes = [
            (np.array([b[0] for b in box.values()]), np.array([b[1] for b in box.values()]))
            for box in boxes
        ]
        ours = output_ranges(policy, boxes)
        ref = reference_bounds(lo, hi, value, fboxes)
        agree = all((r[0].min.value, r[0].max.value) == b for r, b in zip(ours, ref, strict=True))
        t_ours = seconds_per_call(
            lambda p=policy, b=boxes: output_ranges(p, b), repeats, min_run
        ) / len(boxes)
        t_ref = seconds_per_call(
            lambda f=fboxes, lo=lo, hi=hi, v=value: reference_bounds(lo, hi, v, f), repeats, min_run
        ) / len(boxes)
        t_ver = None
        at = addtree(fitted[n][1])
        if at is not None:  # scikit-learn's float32 splits: equal up to box ends in between
            vb = veritas_bounds(at, boxes[0])
            agree &= abs(vb[0] - ref[0][0]) <= 1e-12 and abs(vb[1] - ref[0][1]) <= 1e-12
            it = iter(range(10**12))
            t_ver = seconds_per_call(
                lambda a=at, b=boxes, i=it: veritas_bounds(a, b[next(i) % len(b)]), repeats, min_run
            )
        X = rng.uniform(-1, 1, size=(n_points, 10))
        got = min_perturbation_batch(policy, X, 0, ALLOWED)
        bad = (value < ALLOWED[0]) | (value > ALLOWED[1])
        want = reference_linf(lo, hi, bad, X)
        radii = np.array([np.inf if g.radius is None else g.radius for g in got])
        agree_r = bool(np.allclose(radii, want, rtol=1e-12, atol=1e-300))
        t_b = seconds_per_call(
            lambda p=policy, X=X: min_perturbation_batch(p, X, 0, ALLOWED), repeats, min_run
        ) / len(X)
        t_r = seconds_per_call(
            lambda X=X, lo=lo, hi=hi, bad=bad: reference_linf(lo, hi, bad, X), repeats, min_run
        ) / len(X)
        t_1 = seconds_per_call(
            lambda p=policy, X=X: [min_perturbation(p, x, 0, ALLOWED) for x in X],
            max(1, repeats - 2),
            min_run,
        ) / len(X)
        row = {
            "leaves": stats(policy).leaves,
            "bounds_seconds_per_box": t_ours,
            "reference_bounds_seconds_per_box": t_ref,
            "bounds_ratio": t_ours / t_ref,
            "veritas_seconds_per_box": t_ver,
            "bounds_agree": bool(agree),
            "linf_seconds_per_point": t_b,
            "reference_linf_seconds_per_point": t_r,
            "linf_ratio": t_b / t_r,
            "one_by_one_seconds_per_point": t_1,
            "batch_gain": t_1 / t_b,
            "linf_agree_1e-12": agree_r,
            "points": n_points,
            "boxes": n_boxes,
        }
        scale_rows.append(row)
        ver = f"{t_ver * 1e6:9.0f}" if t_ver else f"{'-':>9}"
        print(
            f"{row['leaves']:>8}{t_ours * 1e6:15.1f}{t_ref * 1e6:9.1f}{t_ours / t_ref:7.2f}"
            f"{ver}{t_b * 1e6:13.1f}{t_r * 1e6:9.1f}{t_b / t_r:7.2f}{t_1 * 1e6:9.0f}"
            f"{t_1 / t_b:11.1f}   agree {agree and agree_r}"
        )
    result["scaling_leaves"] = scale_rows

    print("\nL∞ robustness cost vs points (10k-leaf tree)")
    policy = trees[10_000]
    dom = regions(policy)
    bad = (dom.bias[:, 0] < ALLOWED[0]) | (dom.bias[:, 0] > ALLOWED[1])
    point_rows = []
    for P in (1, 10, 100, 1000):
        X = rng.uniform(-1, 1, size=(P, 10))
        t = seconds_per_call(
            lambda X=X: min_perturbation_batch(policy, X, 0, ALLOWED), max(1, repeats - 2), min_run
        )
        t_r = seconds_per_call(
            lambda X=X: reference_linf(dom.lo, dom.hi, bad, X), max(1, repeats - 2), min_run
        )
        point_rows.append({"points": P, "seconds": t, "reference_seconds": t_r})
        print(
            f"  {P:>5} points: {t * 1e3:9.2f} ms (reference {t_r * 1e3:8.2f} ms, "
            f"ratio {t / t_r:.2f})"
        )
    result["scaling_points"] = point_rows

    print("\noutput_range per query on 16-leaf trees (random boxes; the floor)")
    floor = {}
    icct16 = icct_tree(rng, depth=4, bound=3.0)
    sk16, est16 = sklearn_policy(rng, 16)
    for name, p, span, width in (
        ("icct16 (linear leaves, 2 tanh outputs)", icct16, 3.0, 2.0),
        ("sklearn16 (constant leaves)", sk16, 1.0, 0.6),
    ):
        boxes = random_boxes(rng, p, 50, -span, span, width)
        output_range(p, boxes[0])
        it = iter(range(10**12))
        t = seconds_per_call(
            lambda p=p, b=boxes, i=it: output_range(p, b[next(i) % 50]), repeats, min_run
        )
        floor[name] = {"seconds_per_query": t}
        line = f"  {name:<40}{t * 1e6:8.1f} us"
        at = addtree(est16) if p is sk16 else None
        if at is not None:
            it2 = iter(range(10**12))
            tv = seconds_per_call(
                lambda a=at, b=boxes, i=it2: veritas_bounds(a, b[next(i) % 50]), repeats, min_run
            )
            floor[name]["veritas_seconds_per_query"] = tv
            line += f"   veritas {tv * 1e6:8.1f} us"
        print(line)
    result["floor"] = floor

    print("\ncommand line (fresh interpreter per call, bytecode cached)")
    with tempfile.TemporaryDirectory() as tmp:
        env = {
            **os.environ,
            "PYTHONPATH": os.pathsep.join([str(HERE.parent), os.environ.get("PYTHONPATH", "")]),
            "PYTHONPYCACHEPREFIX": str(Path(tmp) / "pyc"),
        }
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        start = [sys.executable, "-c", "pass"]
        subprocess.run(start, env=env, check=True)
        times = []
        for _ in range(max(3, repeats)):
            s = time.perf_counter()
            subprocess.run(start, env=env, check=True)
            times.append(time.perf_counter() - s)
        cli: dict[str, Any] = {"python_startup_seconds": statistics.median(times)}
        print(f"  python -c pass: {cli['python_startup_seconds'] * 1e3:.0f} ms")
        for example in sorted((HERE.parent / "examples").glob("*.json")):
            t = cli_seconds(["info", str(example)], max(3, repeats), env)
            cli[f"info {example.name}"] = t
            print(f"  icct info {example.name}: {t * 1e3:.0f} ms")
        big = trees.get(100_000)
        if big is not None:
            path = Path(tmp) / "big.json"
            dump(big, path)
            text = path.read_text()
            t_json = seconds_per_call(lambda: json.loads(text), 1, 0.0)
            t_load = seconds_per_call(lambda: load(path), 1, 0.0)
            cli["json_loads_100k_seconds"] = t_json
            cli["icct_load_100k_seconds"] = t_load
            print(
                f"  100k-leaf file ({len(text) / 1e6:.1f} MB): json.loads {t_json:.2f} s, "
                f"icct.ir.load {t_load:.2f} s (every check)"
            )
            code = "import sys; from icct.ir import load; load(sys.argv[1])"
            t = fresh_seconds(code, [str(path)], max(1, repeats - 2), env)
            cli["load 100k"] = t
            print(f"  icct.ir.load in a fresh interpreter (100k leaves): {t:.2f} s")
            for cmd in ("info", "bounds"):
                t = cli_seconds([cmd, str(path)], max(1, repeats - 2), env)
                cli[f"{cmd} 100k"] = t
                print(f"  icct {cmd} (100k leaves): {t:.2f} s")
    result["cli"] = cli

    goals: dict[str, Any] = {}
    for row in scale_rows:
        goals[f"bounds_{row['leaves']}_within_2x"] = row["bounds_ratio"] <= TARGET_RATIO
        goals[f"linf_{row['leaves']}_within_2x"] = row["linf_ratio"] <= TARGET_RATIO
    goals["batch_10x_faster_at_50_points"] = (
        all(r["batch_gain"] >= 10 for r in scale_rows) if n_points == 50 else None
    )
    goals["floor_16_leaves_under_50us"] = all(
        v["seconds_per_query"] * 1e6 <= FLOOR_US for v in floor.values()
    )
    goals["info_examples_under_150ms"] = all(
        v * 1e3 <= INFO_MS for k, v in cli.items() if k.startswith("info ") and "100k" not in k
    )
    if "icct_load_100k_seconds" in cli:
        goals["load_100k_end_to_end_under_1s"] = cli["load 100k"] <= BIG_LOAD_S
        goals["bounds_100k_under_2s"] = cli["bounds 100k"] <= BIG_BOUNDS_S
    result["goals"] = goals
    print(
        "\ngoals: "
        + ", ".join(
            f"{k} {'met' if v else 'NOT met' if v is not None else '-'}" for k, v in goals.items()
        )
    )
    result["environment"] = {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "load_average": os.getloadavg(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2, default=float) + "\n")
    plot(result, args.out.with_suffix(".png"))
    print(f"\nwrote {args.out} and {args.out.with_suffix('.png')}")
    return 0


def plot(result: dict[str, Any], path: Path) -> None:
    """Log-log: seconds per box / per point against leaves, and seconds against points."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["scaling_leaves"]
    leaves = [r["leaves"] for r in rows]
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    for key, label, style in (
        ("bounds_seconds_per_box", "bounds, ours (per box)", "o-"),
        ("reference_bounds_seconds_per_box", "bounds, numpy reference", "o--"),
        ("linf_seconds_per_point", "L∞ batch, ours (per point)", "s-"),
        ("reference_linf_seconds_per_point", "L∞, numpy reference", "s--"),
        ("one_by_one_seconds_per_point", "L∞, one call per point", "s:"),
    ):
        a.loglog(leaves, [r[key] for r in rows], style, label=label)
    ver = [
        (r["leaves"], r["veritas_seconds_per_box"]) for r in rows if r["veritas_seconds_per_box"]
    ]
    if ver:
        a.loglog(*zip(*ver, strict=True), "^-.", label="bounds, veritas (per box)")
    a.set_xlabel("leaves")
    a.set_ylabel("seconds")
    a.set_title("cost against tree size")
    a.legend(fontsize=7)
    pts = result["scaling_points"]
    b.loglog([r["points"] for r in pts], [r["seconds"] for r in pts], "s-", label="L∞ batch, ours")
    b.loglog(
        [r["points"] for r in pts],
        [r["reference_seconds"] for r in pts],
        "s--",
        label="numpy reference",
    )
    b.set_xlabel("points (10k-leaf tree)")
    b.set_ylabel("seconds per batch")
    b.set_title("cost against points")
    b.legend(fontsize=7)
    fig.suptitle(
        "icct leaf-array analyses (shared machine: ratios, not absolute times)", fontsize=9
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    raise SystemExit(main())
