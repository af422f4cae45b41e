"""Environment speed: steps/s and reset time of the SUMO scenarios, libsumo against traci.

For each SUMO id: ``step_ms`` (one RL step with a random action, Python IDM included),
``reset_ms`` (a whole reset: remove and re-add every car, then the warmup steps) and
``readd_ms`` (the same reset with the warmup set to 0: what a reset costs besides
simulating). ``network_build_s`` is the first netconvert build into an empty cache.
The ring (icct/RingAccel-v0) is also run through traci on the same seed and actions; the
trajectories are checked equal and ``ratio`` is traci step time / libsumo step time.
Goals: ring step <= 0.3 ms, reset (re-add) <= 50 ms, ratio >= 10.

Other environments (``icct/LaneKeeping-v0``, ``icct/InvertedPendulum-v5``,
``icct/LunarLanderContinuous-v3``) are timed the same way when ``gymnasium.make`` builds
them, and skipped otherwise. Every number is a median over several runs.

Run from the repository root::

    nice .venv/bin/python bench/envs_speed.py            # writes bench/results/envs.json
    nice .venv/bin/python bench/envs_speed.py --quick    # fewer, shorter runs
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

from envs.sumo import networks, register_sumo_envs
from envs.sumo.registration import ENTRY_POINTS
from envs.sumo.ring import AccelRingEnv

OTHER_IDS = ("icct/LaneKeeping-v0", "icct/InvertedPendulum-v5", "icct/LunarLanderContinuous-v3")


def _actions(space: gymnasium.spaces.Box, n: int, seed: int) -> list[np.ndarray]:
    space.seed(seed)
    return [space.sample() for _ in range(n)]


def _step_seconds(env: gymnasium.Env, actions: list[np.ndarray]) -> float:
    env.reset(seed=0)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return (time.perf_counter() - start) / len(actions)


def _reset_seconds(env: gymnasium.Env, runs: int) -> float:
    env.reset(seed=0)
    times = []
    for k in range(runs):
        start = time.perf_counter()
        env.reset(seed=k + 1)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _without_warmup(cls: type) -> type:
    return type(
        f"{cls.__name__}NoWarmup", (cls,), {"layout": dataclasses.replace(cls.layout, warmup=0)}
    )


def sumo_env(env_id: str, runs: int, steps: int) -> dict[str, Any]:
    make = gymnasium.make(env_id)
    env = make.unwrapped
    actions = _actions(env.action_space, steps, 0)
    try:
        step = statistics.median(_step_seconds(env, actions) for _ in range(runs))
        reset = _reset_seconds(env, runs)
    finally:
        make.close()
    bare = _without_warmup(type(env))()
    try:
        readd = _reset_seconds(bare, max(runs, 5))
    finally:
        bare.close()
    return {
        "step_ms": 1e3 * step,
        "steps_per_s": 1 / step,
        "reset_ms": 1e3 * reset,
        "readd_ms": 1e3 * readd,
        "warmup_steps": env.layout.warmup,
    }


def libsumo_vs_traci(runs: int, steps: int) -> dict[str, Any]:
    actions = _actions(gymnasium.spaces.Box(-1.0, 1.0, (1,), dtype=np.float64), steps, 1)
    result: dict[str, Any] = {}
    trajectories = {}
    for backend in ("libsumo", "traci"):
        env = AccelRingEnv(backend=backend)
        try:
            start = time.perf_counter()
            env.reset(seed=0)
            result[f"{backend}_first_reset_ms"] = 1e3 * (time.perf_counter() - start)
            trajectories[backend] = np.array([env.step(a)[0] for a in actions])
            step = statistics.median(_step_seconds(env, actions) for _ in range(runs))
            result[f"{backend}_step_ms"] = 1e3 * step
        finally:
            env.close()
    result["same_trajectory"] = bool(np.array_equal(trajectories["libsumo"], trajectories["traci"]))
    result["ratio"] = result["traci_step_ms"] / result["libsumo_step_ms"]
    return result


def network_builds() -> dict[str, float]:
    """Seconds of the first netconvert build of each network, into an empty cache."""
    previous = os.environ.get("ICCT_SUMO_CACHE")
    times = {}
    with tempfile.TemporaryDirectory() as empty:
        os.environ["ICCT_SUMO_CACHE"] = empty
        try:
            for name, build in (
                ("rings_220_270", lambda: networks.rings(tuple(range(220, 271)))),
                ("ring_230", lambda: networks.rings((230,))),
                ("ring_230_two_lanes", lambda: networks.rings((230,), lanes=2, speed=12.0)),
                ("figure_eight", networks.figure_eight),
            ):
                start = time.perf_counter()
                build()
                times[name] = time.perf_counter() - start
        finally:
            if previous is None:
                del os.environ["ICCT_SUMO_CACHE"]
            else:
                os.environ["ICCT_SUMO_CACHE"] = previous
    return times


def other_env(env_id: str, runs: int, steps: int) -> dict[str, Any] | str:
    try:
        import envs  # noqa: F401  (registers the other icct/ ids, if built)

        env = gymnasium.make(env_id)
    except Exception as error:  # any failure to build means: not available here
        return f"skipped: {type(error).__name__}: {error}"
    try:
        actions = _actions(env.action_space, steps, 0)
        step = statistics.median(_step_seconds(env, actions) for _ in range(runs))
        return {"step_ms": 1e3 * step, "steps_per_s": 1 / step}
    finally:
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer, shorter runs")
    args = parser.parse_args()
    runs, steps = (3, 300) if args.quick else (5, 2000)
    register_sumo_envs()
    results: dict[str, Any] = {
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count()},
        "runs": runs,
        "steps": steps,
        "network_build_s": network_builds(),
        "sumo": {env_id: sumo_env(env_id, runs, steps) for env_id in ENTRY_POINTS},
        "ring_libsumo_vs_traci": libsumo_vs_traci(runs, max(100, steps // 10)),
        "other": {env_id: other_env(env_id, runs, steps) for env_id in OTHER_IDS},
    }
    print(f"{'env':28} {'step ms':>8} {'steps/s':>9} {'reset ms':>9} {'re-add ms':>9}")
    for env_id, row in results["sumo"].items():
        print(
            f"{env_id:28} {row['step_ms']:8.3f} {row['steps_per_s']:9.0f} "
            f"{row['reset_ms']:9.1f} {row['readd_ms']:9.2f}"
        )
    for env_id, row in results["other"].items():
        if isinstance(row, dict):
            print(f"{env_id:28} {row['step_ms']:8.3f} {row['steps_per_s']:9.0f}")
        else:
            print(f"{env_id:28} {row}")
    vs = results["ring_libsumo_vs_traci"]
    print(
        f"ring libsumo {vs['libsumo_step_ms']:.3f} ms/step, traci {vs['traci_step_ms']:.3f} "
        f"ms/step: ratio {vs['ratio']:.1f}, same trajectory: {vs['same_trajectory']}"
    )
    print(
        "network first build (s): "
        + ", ".join(f"{name} {seconds:.2f}" for name, seconds in results["network_build_s"].items())
    )
    out = Path(__file__).parent / "results" / ("envs-quick.json" if args.quick else "envs.json")
    out.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
