"""Closed-loop safety: polytopes against z3 BMC and intervals, side by side in one run.

Loops (examples/):
- double integrator: car_following.json (2 leaves, clip) on car_following_plant.toml
  (dt 0.1), X0 gap 15..25 m, relative speed -2..2 m/s, safe ``gap >= 5``;
- cart-pole: inverted_pendulum.json (4 leaves, tanh_affine) on cartpole_plant.toml
  (dt 0.02), X0 |cart_position| <= 0.05, |pole_angle| <= 0.02, |velocities| <= 0.05, safe
  ``-0.2 <= pole_angle <= 0.2``.
Columns, each with the same BUDGET seconds of wall time (``check_closed_loop``'s timeout):
``polytopes`` (the default method), ``bmc`` (z3, interval boxes as constraints) and
``intervals``; horizons grow until a method runs out of budget (later horizons skipped for
it). Then: a forward invariant for the double integrator (``--horizon inf``), and how the
polytope method's cost grows per step (pieces and seconds at every 10th step) on the
longest horizon each loop finishes. The machine may be shared: the load average is
recorded, and the times are one run each (the methods' answers, not their variance, are
the point).

Run from the repository root (about 8 minutes)::

    .venv/bin/python bench/closed_loop.py      # table + bench/results/closed_loop.json
"""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path
from typing import Any

from icct.ir import load
from verify.closed_loop import check_closed_loop, parse_init, parse_safe
from verify.plants import load_plant

RESULTS = Path(__file__).resolve().parent / "results" / "closed_loop.json"
BUDGET = 60.0
LOOPS = {
    "double integrator": (
        "examples/car_following.json",
        "examples/car_following_plant.toml",
        "gap=15:25,relative_speed=-2:2",
        "gap >= 5",
        (10, 30, 50, 100),
    ),
    "cart-pole": (
        "examples/inverted_pendulum.json",
        "examples/cartpole_plant.toml",
        "cart_position=-0.05:0.05,pole_angle=-0.02:0.02,cart_velocity=-0.05:0.05,"
        "pole_angular_velocity=-0.05:0.05",
        "-0.2 <= pole_angle <= 0.2",
        (10, 20, 50, 100),
    ),
}
METHODS = ("polytopes", "bmc", "intervals")


def run(name: str, horizon: int | None, method: str) -> dict[str, Any]:
    policy_path, plant_path, init_spec, safe_spec, _ = LOOPS[name]
    policy, plant = load(policy_path), load_plant(plant_path)
    init, safe = parse_init(plant, init_spec), parse_safe(plant, safe_spec)
    t = time.perf_counter()
    r = check_closed_loop(
        policy,
        plant,
        init,
        safe,
        horizon,
        method=method,  # type: ignore[arg-type]
        timeout=BUDGET,
    )
    return {
        "status": r.status,
        "seconds": time.perf_counter() - t,
        "reason": r.reason,
        "proved_steps": r.step if r.status == "unknown" else None,
        "steps": [{"step": s.step, "pieces": s.pieces, "seconds": s.seconds} for s in r.stats],
        "invariant_halfspaces": None if r.invariant is None else len(r.invariant["b"]),
    }


def main() -> None:
    rows: list[dict[str, Any]] = []
    for name, (*_, horizons) in LOOPS.items():
        open_ = dict.fromkeys(METHODS, True)
        for h in horizons:
            row: dict[str, Any] = {"loop": name, "horizon": h}
            for m in METHODS:
                if not open_[m]:
                    row[m] = None
                    continue
                row[m] = run(name, h, m)
                open_[m] = row[m]["seconds"] < BUDGET and row[m]["status"] != "unknown"
            rows.append(row)
            print(_line(row), flush=True)
    forever = run("double integrator", None, "auto")
    print(
        f"double integrator, horizon inf: {forever['status']} in {forever['seconds']:.2f} s "
        f"({forever['invariant_halfspaces']} half-spaces)",
        flush=True,
    )
    growth = {}
    for name in LOOPS:
        done = [
            r
            for r in rows
            if r["loop"] == name and r["polytopes"] and r["polytopes"]["status"] == "safe"
        ]
        if done:
            steps = done[-1]["polytopes"]["steps"]
            growth[name] = steps
            print(
                f"{name}, horizon {done[-1]['horizon']}: "
                + "; ".join(
                    f"step {s['step']}: {s['pieces']} pieces, {s['seconds']:.2f} s"
                    for s in steps
                    if s["step"] % 10 == 0
                )
            )
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(
        json.dumps(
            {
                "setup": {
                    "budget_seconds": BUDGET,
                    "loops": {k: v[:4] for k, v in LOOPS.items()},
                    "python": platform.python_version(),
                    "machine": platform.machine(),
                    "cpus": os.cpu_count(),
                    "load_average": os.getloadavg(),
                },
                "rows": rows,
                "forever": forever,
                "growth": growth,
            },
            indent=2,
        )
        + "\n"
    )
    print(f"wrote {RESULTS}")


def _cell(v: dict[str, Any] | None) -> str:
    if v is None:
        return "-"
    extra = f" ({v['proved_steps']} proved)" if v["proved_steps"] else ""
    return f"{v['seconds']:.2f} s {v['status']}{extra}"


def _line(row: dict[str, Any]) -> str:
    return f"{row['loop']:<18} N={row['horizon']:>3}  " + "  ".join(
        f"{m}: {_cell(row[m]):<28}" for m in METHODS
    )


if __name__ == "__main__":
    main()
