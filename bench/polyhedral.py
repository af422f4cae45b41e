"""Linear properties by LP per leaf (``method="lp"``) against z3 (``method="smt"``), same run.

Trees: complete, dense linear leaves (``dense_tree``): 6 inputs on [-1, 1], one identity
output whose every leaf uses all 6 inputs; depth 6, 8, 10 (64, 256, 1,024 leaves). Property:
``assume = "x0 + x1 <= 0.3 and x2 - x3 >= -0.2"`` (not a box: the leaf-box method cannot
take it), ``guarantee = "y0 <= c"`` with c 0.5 below (violated) and 0.5 above (proved) the
LP's maximum. LP times are medians of 3 cold runs (a fresh policy object each, so the leaf
regions are rebuilt); z3 runs once per case with a 30 s budget and is skipped for larger
trees once it times out. Then 200 generated linear properties (random trees of 16-256
leaves, identity or clip outputs, sums and differences of inputs and outputs, disjunctions)
are decided by LP: the count of unknown answers is the number to watch (target 0).

Run from the repository root (about 3 minutes)::

    .venv/bin/python bench/polyhedral.py        # table + bench/results/polyhedral.json
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from icct.ir import (
    Input,
    LinearLeaf,
    LinearOutput,
    Output,
    Policy,
    Split,
    Term,
    Transform,
    dumps,
    loads,
)
from verify import check, loads_properties

RESULTS = Path(__file__).resolve().parent / "results" / "polyhedral.json"
ASSUME = "x0 + x1 <= 0.3 and x2 - x3 >= -0.2"
Z3_BUDGET = 30


def dense_tree(depth: int, n: int = 6, seed: int = 0, kind: str = "identity") -> Policy:
    rng = np.random.default_rng(seed)
    nodes: list[object] = [
        Split(
            int(rng.integers(n)),
            "<=",
            round(float(rng.uniform(-0.8, 0.8)), 3),
            2 * i + 1,
            2 * i + 2,
        )
        for i in range(2**depth - 1)
    ]
    nodes += [
        LinearLeaf(
            (
                LinearOutput(
                    round(float(rng.uniform(-1, 1)), 3),
                    tuple(Term(f, round(float(rng.uniform(-2, 2)), 3)) for f in range(n)),
                ),
            )
        )
        for _ in range(2**depth)
    ]
    transform = Transform("clip", -2.0, 2.5) if kind == "clip" else Transform()
    return Policy(
        name=f"dense{2**depth}",
        inputs=tuple(Input(f"x{i}", low=-1.0, high=1.0) for i in range(n)),
        outputs=(Output("y0", transform=transform),),
        nodes=tuple(nodes),
    )  # type: ignore[arg-type]


def props(policy: Policy, guarantee: str, timeout: float = Z3_BUDGET) -> object:
    return loads_properties(
        policy,
        f'[[property]]\nname = "p"\nassume = "{ASSUME}"\n'
        f'guarantee = "{guarantee}"\ntimeout = {timeout}\n',
    )


def timed(policy: Policy, guarantee: str, method: str, runs: int) -> tuple[float, str]:
    times, status = [], ""
    for _ in range(runs):
        fresh = loads(dumps(policy))
        t = time.perf_counter()
        (r,) = check(fresh, props(fresh, guarantee), method=method)  # type: ignore[arg-type]
        times.append(time.perf_counter() - t)
        status = r.status
    return statistics.median(times), status


def lp_maximum(policy: Policy) -> float:
    """The largest y0 over the assumption: bisection on c with the LP method."""
    lo, hi = -20.0, 20.0
    for _ in range(30):
        mid = (lo + hi) / 2
        (r,) = check(policy, props(policy, f"y0 <= {mid!r}"), method="lp")
        lo, hi = (mid, hi) if r.status == "violated" else (lo, mid)
    return hi


def generated(count: int = 200, seed: int = 7) -> dict[str, object]:
    rng = np.random.default_rng(seed)
    tally = {"proved": 0, "violated": 0, "unknown": 0}
    seconds = []
    unknown_examples = []
    for k in range(count):
        policy = dense_tree(
            int(rng.integers(4, 9)),
            seed=int(rng.integers(1 << 30)),
            kind=("identity", "clip")[k % 2],
        )
        a, b = rng.choice(6, size=2, replace=False)
        s, t = (round(float(v), 3) for v in rng.uniform(-1, 1, 2))
        c = round(float(rng.uniform(-3, 14)), 3)  # |y0| reaches 13: both verdicts
        forms = [
            f"x{a} + x{b} <= {s}",
            f"x{a} - 2 * x{b} >= {s} or x{b} >= {t}",
            f"not (x{a} < {s}) and x{b} - x{a} <= {t}",
        ]
        guarantees = [f"y0 <= {c}", f"y0 - x{a} <= {c}", f"y0 >= {c} or x{b} <= {t}"]
        text = (
            f'[[property]]\nname = "g{k}"\nassume = "{forms[k % 3]}"\n'
            f'guarantee = "{guarantees[(k // 3) % 3]}"\n'
        )
        ps = loads_properties(policy, text)
        t0 = time.perf_counter()
        (r,) = check(policy, ps, method="lp")
        seconds.append(time.perf_counter() - t0)
        tally[r.status] += 1
        if r.status == "unknown" and len(unknown_examples) < 5:
            unknown_examples.append({"property": text, "reason": r.reason})
    return {
        "count": count,
        **tally,
        "median_seconds": statistics.median(seconds),
        "max_seconds": max(seconds),
        "unknown_examples": unknown_examples,
    }


def main() -> None:
    rows = []
    z3_open = True
    for depth in (6, 8, 10):
        policy = dense_tree(depth)
        top = lp_maximum(policy)
        for label, c in (("violated", top - 0.5), ("proved", top + 0.5)):
            guarantee = f"y0 <= {round(c, 3)!r}"
            lp_s, lp_status = timed(policy, guarantee, "lp", 3)
            row = {"leaves": 2**depth, "case": label, "lp_seconds": lp_s, "lp": lp_status}
            if z3_open:
                z3_s, z3_status = timed(policy, guarantee, "smt", 1)
                row |= {"z3_seconds": z3_s, "z3": z3_status, "ratio": z3_s / lp_s}
                z3_open = z3_status != "unknown"
            rows.append(row)
            z3_text = (
                f"z3 {row['z3_seconds']:7.2f} s {row['z3']:<9} ratio {row['ratio']:7.1f}x"
                if "z3" in row
                else "z3 skipped (timed out on a smaller tree)"
            )
            print(
                f"{2**depth:5d} leaves {label:<9} lp {lp_s * 1000:8.1f} ms {lp_status:<9} "
                f"{z3_text}",
                flush=True,
            )
    gen = generated()
    print(
        f"generated: {gen['count']} properties, {gen['proved']} proved, {gen['violated']} "
        f"violated, {gen['unknown']} unknown; median {gen['median_seconds'] * 1000:.1f} ms, "
        f"max {gen['max_seconds'] * 1000:.1f} ms"
    )
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(
        json.dumps(
            {
                "setup": {
                    "assume": ASSUME,
                    "z3_budget_seconds": Z3_BUDGET,
                    "python": platform.python_version(),
                    "machine": platform.machine(),
                    "cpus": os.cpu_count(),
                    "load_average": os.getloadavg(),
                },
                "dense_trees": rows,
                "generated": gen,
            },
            indent=2,
        )
        + "\n"
    )
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
