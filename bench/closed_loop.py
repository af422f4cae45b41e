"""Closed-loop BMC time vs horizon N on the inverted-pendulum example, and interval time.

Policy examples/inverted_pendulum.json (4 linear leaves, tanh_affine force) on the
linearized cart-pole examples/cartpole_plant.toml (dt = 0.02 s); X0: |cart_position| <=
0.05, |pole_angle| <= 0.02, |velocities| <= 0.05; safe: |pole_angle| <= 0.2. Columns:

- ``bmc``: ``verify.closed_loop.bmc`` as the CLI runs it (interval boxes added as
  constraints, checks the boxes decide skipped; z3 for the rest), one timed run.
- ``bmc_z3``: the same without the boxes (``prune=False``): every step's check goes to z3.
- ``intervals``: ``verify.closed_loop.intervals`` (median of runs, benchlib).

A column stops growing N once a run exceeds BUDGET seconds or ends "unknown". Run from the
repository root::

    .venv/bin/python bench/closed_loop.py        # table + bench/results/closed_loop.json
"""

from __future__ import annotations

import json
import os
import platform
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # benchlib
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # icct, verify

from benchlib import seconds_per_call

from icct.ir import load
from verify.closed_loop import bmc, intervals, parse_init, parse_safe
from verify.plants import load_plant

BUDGET = 20.0  # seconds per run (also the z3 timeout)
HORIZONS = (1, 2, 3, 5, 10, 15, 20, 30, 40, 50)
INIT = ("cart_position=-0.05:0.05,pole_angle=-0.02:0.02,cart_velocity=-0.05:0.05,"
        "pole_angular_velocity=-0.05:0.05")
SAFE = "-0.2 <= pole_angle <= 0.2"


def main() -> None:
    policy = load("examples/inverted_pendulum.json")
    plant = load_plant("examples/cartpole_plant.toml")
    init, safe = parse_init(plant, INIT), parse_safe(plant, SAFE)
    rows = []
    open_cols = {"bmc": True, "bmc_z3": True}
    for n in HORIZONS:
        row: dict[str, object] = {"N": n}
        for col, prune in (("bmc", True), ("bmc_z3", False)):
            if not open_cols[col]:
                row[col] = None
                continue
            r = bmc(policy, plant, init, safe, n, timeout=BUDGET, prune=prune)
            row[col] = {"seconds": r.seconds, "status": r.status, "reason": r.reason}
            open_cols[col] = r.seconds <= BUDGET and r.status != "unknown"
        iv = intervals(policy, plant, init, safe, n)
        row["intervals"] = {"seconds": seconds_per_call(
            lambda n=n: intervals(policy, plant, init, safe, n), 5, 0.2), "status": iv.status}
        rows.append(row)
        print(_line(row), flush=True)
    out = {"setup": {"policy": "examples/inverted_pendulum.json",
                     "plant": "examples/cartpole_plant.toml", "init": INIT, "safe": SAFE,
                     "budget_seconds": BUDGET, "python": platform.python_version(),
                     "machine": platform.machine(), "cpus": os.cpu_count()}, "rows": rows}
    path = Path("bench/results/closed_loop.json")
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {path}")


def _cell(v: object) -> str:
    if v is None:
        return "-"
    assert isinstance(v, dict)
    return f"{v['seconds']:.3g} s {v['status']}"


def _line(row: dict[str, object]) -> str:
    return (f"N={row['N']:>3}  bmc: {_cell(row['bmc']):<22} bmc_z3: {_cell(row['bmc_z3']):<22}"
            f" intervals: {_cell(row['intervals'])}")


if __name__ == "__main__":
    main()
