"""SAC training with the ICCT actor: throughput against the MLP actor, and a reproduction
of the Inverted Pendulum row of Table 7.1 (ICCT, 4 leaves, 2-feature leaves).

1. Throughput: env steps per second of ``learn()`` for SAC with the ICCT actor and with
   SB3's default MLP actor ([256, 256]), same critic ([256, 256]), same settings, on
   InvertedPendulum-v5, alternated in the same run (median of the repeats). Goal: ICCT at
   least 0.7x the MLP.
2. Reproduction: 3 seeds of ``icct.train.train_run`` (ICCT 4 leaves, e = 2), each with the
   budget below; per seed the final deterministic evaluation return of the torch model and
   of the exported IR policy (``icct.train.rollout``, the reference evaluator) on the same
   episode seeds, and the first evaluation step whose mean return reached 1000 (the
   episode cap). The dissertation trains 500k steps with batch 1024 and 10k random steps;
   this budget is far smaller and stated in the results. For context, SB3's default MLP
   actor is trained with the same SAC settings and budget on seed 0 and evaluated the same
   way: it tells whether the budget or the tree holds the return back.

torch runs on one thread (fastest for these sizes on shared cores; see train_run).

Run from the repository root::

    .venv/bin/python bench/train.py           # writes bench/results/train.json
    .venv/bin/python bench/train.py --quick   # writes bench/results/train-quick.json
    .venv/bin/python bench/train.py --part mlp_reference   # one part, merged into the JSON
    .venv/bin/python bench/train.py --budget reference --part reproduction   # batch 1024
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

import torch
from stable_baselines3 import SAC

from icct.train import (
    EvaluationCallback,
    TrainConfig,
    make_env,
    make_sac,
    train_run,
)
from icct.train.runs import EVAL_SEED

ENV = "InvertedPendulum-v5"
RESULTS = Path(__file__).parent / "results"

BUDGETS = {
    "full": {"throughput_steps": 2000, "throughput_repeats": 3, "seeds": 3, "steps": 40_000,
             "eval_every": 4_000, "eval_episodes": 5, "learning_starts": 1_000,
             "batch_size": 256},
    "quick": {"throughput_steps": 800, "throughput_repeats": 1, "seeds": 3, "steps": 1_500,
              "eval_every": 500, "eval_episodes": 2, "learning_starts": 500,
              "batch_size": 256},
    # The reference code's batch and random steps (notes/reference-code.md), one seed.
    "reference": {"throughput_steps": 2000, "throughput_repeats": 1, "seeds": 1,
                  "steps": 40_000, "eval_every": 4_000, "eval_episodes": 5,
                  "learning_starts": 10_000, "batch_size": 1024},
}


def _steps_per_second(agent: SAC, steps: int) -> float:
    start = time.perf_counter()
    agent.learn(total_timesteps=steps)
    return steps / (time.perf_counter() - start)


def throughput(budget: dict[str, Any]) -> dict[str, Any]:
    """Median env steps/s of SAC learn() with each actor, alternated run by run."""
    steps = budget["throughput_steps"]
    common = {
        "learning_rate": 5e-4, "batch_size": budget["batch_size"], "tau": 0.01,
        "gamma": 0.99, "learning_starts": steps // 4, "device": "cpu", "verbose": 0}
    rates: dict[str, list[float]] = {"icct": [], "mlp": []}
    for repeat in range(budget["throughput_repeats"]):
        icct = make_sac(make_env(ENV), leaves=4, features=2, seed=repeat,
                        learning_starts=steps // 4, batch_size=budget["batch_size"])
        mlp = SAC("MlpPolicy", make_env(ENV), seed=repeat, **common)
        rates["icct"].append(_steps_per_second(icct, steps))
        rates["mlp"].append(_steps_per_second(mlp, steps))
    icct_rate, mlp_rate = statistics.median(rates["icct"]), statistics.median(rates["mlp"])
    return {"steps_per_run": steps, "learning_starts": steps // 4, "runs": rates,
            "icct_steps_per_s": icct_rate, "mlp_steps_per_s": mlp_rate,
            "ratio": icct_rate / mlp_rate}


def reproduction(budget: dict[str, Any]) -> list[dict[str, Any]]:
    """One training run per seed; returns of torch and IR, and steps to reach 1000."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(budget["seeds"]):
            config = TrainConfig(ENV, "sac", leaves=4, features=2, steps=budget["steps"],
                                 seed=seed, eval_every=budget["eval_every"],
                                 eval_episodes=budget["eval_episodes"],
                                 learning_starts=budget["learning_starts"],
                                 batch_size=budget["batch_size"])
            summary = train_run(config, Path(tmp) / f"seed{seed}", stream=None)
            reached = next((e["step"] for e in summary["evaluations"] if e["mean"] >= 1000),
                           None)
            torch_r, ir_r = summary["final"]["torch"], summary["final"]["ir"]
            rows.append({"seed": seed, "torch_mean": statistics.mean(torch_r),
                         "ir_mean": statistics.mean(ir_r), "torch_returns": torch_r,
                         "ir_returns": ir_r, "steps_to_1000": reached,
                         "curve": [(e["step"], e["mean"]) for e in summary["evaluations"]],
                         "train_seconds": summary["train_seconds"]})
            print(f"  seed {seed}: torch {rows[-1]['torch_mean']:.1f}, IR "
                  f"{rows[-1]['ir_mean']:.1f}, reached 1000 at {reached} steps "
                  f"({summary['train_seconds']:.0f} s)", flush=True)
    return rows


def mlp_reference(budget: dict[str, Any], seed: int = 0) -> dict[str, Any]:
    """SAC with SB3's MLP actor, same settings and evaluation as the ICCT runs."""
    agent = SAC("MlpPolicy", make_env(ENV), seed=seed, learning_rate=5e-4,
                batch_size=budget["batch_size"], tau=0.01, gamma=0.99,
                learning_starts=budget["learning_starts"], device="cpu", verbose=0)
    callback = EvaluationCallback(ENV, budget["eval_every"], budget["eval_episodes"],
                                  EVAL_SEED, budget["steps"], None)
    start = time.perf_counter()
    agent.learn(total_timesteps=budget["steps"], callback=callback)
    curve = [(e["step"], e["mean"]) for e in callback.evaluations]
    reached = next((step for step, mean in curve if mean >= 1000), None)
    row = {"seed": seed, "final_mean": curve[-1][1], "steps_to_1000": reached, "curve": curve,
           "train_seconds": time.perf_counter() - start}
    print(f"  MLP actor, seed {seed}: final {row['final_mean']:.1f}, reached 1000 at "
          f"{reached} steps ({row['train_seconds']:.0f} s)", flush=True)
    return row


PARTS = ("throughput", "reproduction", "mlp_reference")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a small budget (smoke run)")
    parser.add_argument("--budget", choices=sorted(BUDGETS), default=None,
                        help="a named budget (default: full; --quick is --budget quick)")
    parser.add_argument("--part", choices=(*PARTS, "all"), default="all",
                        help="run one part only; its result replaces that part in the JSON")
    args = parser.parse_args()
    name = args.budget or ("quick" if args.quick else "full")
    budget = BUDGETS[name]
    torch.set_num_threads(1)
    out = RESULTS / ("train.json" if name == "full" else f"train-{name}.json")
    result = json.loads(out.read_text()) if args.part != "all" and out.exists() else {}
    if result.get("budget", budget) != budget:
        parser.error(f"{out} was written with another budget; run --part all")
    print(f"budget ({name}): {budget}")
    if args.part in ("throughput", "all"):
        speed = result["throughput"] = throughput(budget)
        print(f"SAC env steps/s on {ENV}: ICCT actor {speed['icct_steps_per_s']:.1f}, "
              f"MLP actor {speed['mlp_steps_per_s']:.1f}, ratio {speed['ratio']:.2f} "
              f"(goal >= 0.7)", flush=True)
    if args.part in ("reproduction", "all"):
        print(f"Table 7.1 Inverted Pendulum row, ICCT 4 leaves e=2, {budget['seeds']} seeds "
              f"x {budget['steps']} steps:")
        result["reproduction"] = reproduction(budget)
    if args.part in ("mlp_reference", "all"):
        result["mlp_reference"] = mlp_reference(budget)
    result.update(budget=budget, env=ENV, machine={
        "cpus": os.cpu_count(), "python": platform.python_version(),
        "torch": torch.__version__, "load": os.getloadavg()})
    RESULTS.mkdir(exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
