"""What Ray Tune costs per trial: the same tiny SAC trials run by ``icct sweep``'s runner
on a local Ray with one CPU (one trial at a time) and in a plain loop in this process
(``icct.sweep.trial.run_trial``, the function each Ray worker runs), alternated repeat by
repeat.

Reported: the wall time of each, Ray's start and shutdown alone (``ray.init`` +
``ray.shutdown`` without trials), and the overhead per trial: (Ray sweep - Ray start -
plain loop) / trials, with workers reused from trial to trial (``icct sweep``'s default)
and with a fresh worker process per trial (Tune's default), whose overhead includes
importing torch, stable-baselines3 and the simulator in every trial; the plain loop imports
them once (a warm-up trial before timing). "trial body": the median seconds a trial
records (run_trial's own clock). The trials themselves are as small as a trial can
be (200 SAC steps, 1 evaluation episode), so the overhead is an upper bound on what it
adds to a real trial (minutes to hours).

Run from the repository root::

    .venv/bin/python bench/sweep_overhead.py [--trials 4] [--repeats 1] [--cpus 1]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

# bench/envs.py would shadow the ``envs`` package that icct.train imports: the repository first.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from icct.sweep import parse_doc
from icct.sweep.runner import import_ray, run_sweep, start_ray
from icct.sweep.trial import run_trial

RESULTS = Path(__file__).parent / "results"
TINY = {
    "env": "icct/InvertedPendulum-v5",
    "steps": 200,
    "learning_starts": 150,
    "eval_every": 200,
    "validation_episodes": 1,
    "eval_episodes": 1,
    "batch_size": 32,
    "critic": [16],
    "gradient_steps": 1,
    "leaves": [2],
    "features": [1],
}


def plain(trials: list[Any]) -> tuple[float, list[float]]:
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        seconds = [run_trial(t, tmp)["seconds"] for t in trials]
        return time.perf_counter() - start, seconds


def on_ray(trials: list[Any], cpus: int, reuse: bool) -> tuple[float, list[float]]:
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        found = run_sweep(trials, Path(tmp) / "sweep", cpus=cpus, stream=None, reuse_workers=reuse)
        total = time.perf_counter() - start
    bad = [r["error"] for r in found.values() if r["status"] != "ok"]
    if bad:
        raise SystemExit(f"a trial failed on Ray: {bad[0]}")
    return total, [r["seconds"] for r in found.values()]


def ray_start(cpus: int) -> float:
    ray, _ = import_ray()
    start = time.perf_counter()
    start_ray(ray, None, cpus)
    ray.shutdown()
    return time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument(
        "--cpus",
        type=int,
        default=1,
        help="CPUs of the local Ray (default: 1, so both run one trial at a time)",
    )
    args = ap.parse_args()
    trials = parse_doc({**TINY, "seeds": list(range(args.trials))})
    warm = parse_doc({**TINY, "seeds": [99]})
    with tempfile.TemporaryDirectory() as tmp:
        run_trial(warm[0], tmp)  # imports torch, SB3, MuJoCo once in this process
    runs: dict[str, list[Any]] = {"plain": [], "ray": [], "ray_fresh": [], "ray_start": []}
    for repeat in range(args.repeats):
        runs["ray_start"].append(ray_start(args.cpus))
        for key, fn in (
            ("plain", lambda: plain(trials)),
            ("ray", lambda: on_ray(trials, args.cpus, True)),
            ("ray_fresh", lambda: on_ray(trials, args.cpus, False)),
        ):
            total, per_trial = fn()
            runs[key].append({"total": total, "trial_seconds": per_trial})
            print(f"  repeat {repeat}: {key} {total:.1f} s", flush=True)
    totals = {
        k: statistics.median(r["total"] for r in runs[k]) for k in ("plain", "ray", "ray_fresh")
    }
    body = {
        k: statistics.median(s for r in runs[k] for s in r["trial_seconds"])
        for k in ("plain", "ray", "ray_fresh")
    }
    start = statistics.median(runs["ray_start"])
    n = args.trials
    overhead = {k: (totals[k] - start - totals["plain"]) / n for k in ("ray", "ray_fresh")}
    result = {
        "trials": n,
        "repeats": args.repeats,
        "ray_cpus": args.cpus,
        "trial": TINY,
        "total_s": totals,
        "ray_start_s": start,
        "overhead_per_trial_s": overhead,
        "trial_body_s_median": body,
        "runs": runs,
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "load_average_at_end": os.getloadavg(),
        },
    }
    print(
        f"\n{n} trials of {TINY['steps']} SAC steps, one at a time "
        f"(Ray: {args.cpus} CPU), median of {args.repeats}"
    )
    print(f"Ray start + stop alone: {start:.1f} s")
    print(f"{'':34}{'total s':>9}{'overhead/trial s':>18}{'trial body s':>14}")
    for key, what in (
        ("plain", "plain loop (in process)"),
        ("ray", "icct sweep (workers reused)"),
        ("ray_fresh", "icct sweep (a worker per trial)"),
    ):
        extra = f"{overhead[key]:>18.1f}" if key in overhead else f"{'-':>18}"
        print(f"{what:34}{totals[key]:>9.1f}{extra}{body[key]:>14.1f}")
    RESULTS.mkdir(exist_ok=True)
    out = RESULTS / "sweep_overhead.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
