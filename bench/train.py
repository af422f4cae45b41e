"""The RL learners' cost and the discrete learner's distribution over seeds.

1. ``throughput``: env steps per second of SAC ``learn()`` with the ICCT actor and with SB3's
   MLP actor ([256, 256]) on icct/InvertedPendulum-v5, both with the recipe's SAC settings
   (``icct.recipe.TrainConfig``), alternated in the same run (median of the repeats).
2. ``idct_ppo``: PPO with an 8-leaf IDCT on CartPole-v1 (``icct train --algo ppo``) on
   seeds 0-9: the final deterministic return of the IR policy and of the float64 tree on the
   same episodes, the learning curve (one PNG), wall time and steps/s.

The ICCT-SAC recipe itself (its study, its 10 seeds and the MLP actor beside it) is
bench/train_recipe.py; distillation is bench/distill.py. torch runs on one thread.

Run from the repository root::

    .venv/bin/python bench/train.py [--part throughput|idct_ppo|all] [--quick]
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

from icct.recipe import TrainConfig
from icct.train import train_run
from icct.train.runs import make_agent

ENV = "icct/InvertedPendulum-v5"
RESULTS = Path(__file__).parent / "results"
PPO_ENV = "CartPole-v1"


def _steps_per_second(agent: Any, steps: int) -> float:
    start = time.perf_counter()
    agent.learn(total_timesteps=steps)
    return steps / (time.perf_counter() - start)


def throughput(steps: int, repeats: int) -> dict[str, Any]:
    """Median env steps/s of SAC learn() with each actor, alternated run by run."""
    rates: dict[str, list[float]] = {"icct": [], "mlp": []}
    for repeat in range(repeats):
        for actor, key in (("tree", "icct"), ("mlp", "mlp")):
            agent = make_agent(
                TrainConfig(ENV, actor=actor, seed=repeat, learning_starts=steps // 4)
            )
            rates[key].append(_steps_per_second(agent, steps))
    icct, mlp = statistics.median(rates["icct"]), statistics.median(rates["mlp"])
    return {
        "steps_per_run": steps,
        "learning_starts": steps // 4,
        "runs": rates,
        "icct_steps_per_s": icct,
        "mlp_steps_per_s": mlp,
        "ratio": icct / mlp,
    }


def idct_ppo(steps: int, seeds: list[int]) -> dict[str, Any]:
    """PPO with an 8-leaf IDCT on CartPole, one run per seed."""
    rows = []
    for seed in seeds:
        config = TrainConfig(
            PPO_ENV,
            "ppo",
            leaves=8,
            steps=steps,
            seed=seed,
            eval_every=max(steps // 10, 1),
            eval_episodes=5,
            learning_rate=3e-4,
            batch_size=64,
        )
        with tempfile.TemporaryDirectory() as tmp:
            summary = train_run(config, Path(tmp) / "run", stream=None)
        final = summary["final"]
        rows.append(
            {
                "seed": seed,
                "ir": final["ir"],
                "torch_float64": final["torch"],
                "torch_float32": final["torch_float32"],
                "curve": [(e["step"], e["mean"]) for e in summary["evaluations"]],
                "train_seconds": summary["train_seconds"],
                "steps_per_second": summary["env_steps_per_second"],
            }
        )
        print(
            f"  IDCT-PPO seed {seed}: IR {statistics.mean(final['ir']):.1f} "
            f"({summary['train_seconds']:.0f} s)",
            flush=True,
        )
    finals = [statistics.mean(r["ir"]) for r in rows]
    return {
        "env": PPO_ENV,
        "leaves": 8,
        "steps": steps,
        "per_seed": rows,
        "ir_return": {"min": min(finals), "median": statistics.median(finals), "max": max(finals)},
        "torch_equals_ir": all(r["ir"] == r["torch_float64"] for r in rows),
        "seconds_median": statistics.median(r["train_seconds"] for r in rows),
        "steps_per_second_median": statistics.median(r["steps_per_second"] for r in rows),
    }


def plot_curves(rows: list[dict[str, Any]], title: str, out: Path) -> None:
    """Evaluation return against steps, one line per seed and the median."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    for row in rows:
        ax.plot(*zip(*row["curve"], strict=True), color="tab:blue", alpha=0.3)
    steps = [s for s, _ in rows[0]["curve"]]
    median = [statistics.median(r["curve"][i][1] for r in rows) for i in range(len(steps))]
    ax.plot(steps, median, color="black", marker="o", label=f"median of {len(rows)} seeds")
    ax.set(xlabel="environment steps", ylabel="evaluation return (float32 model)", title=title)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=("throughput", "idct_ppo", "all"), default="all")
    parser.add_argument("--quick", action="store_true", help="a smoke-test budget")
    args = parser.parse_args()
    torch.set_num_threads(1)
    RESULTS.mkdir(exist_ok=True)
    out = RESULTS / ("train-quick.json" if args.quick else "train.json")
    result = json.loads(out.read_text()) if out.exists() else {}
    if args.part in ("throughput", "all"):
        speed = result["throughput"] = throughput(
            400 if args.quick else 2000, 1 if args.quick else 3
        )
        print(
            f"SAC env steps/s on {ENV}: ICCT actor {speed['icct_steps_per_s']:.1f}, MLP "
            f"actor {speed['mlp_steps_per_s']:.1f}, ratio {speed['ratio']:.2f}",
            flush=True,
        )
    if args.part in ("idct_ppo", "all"):
        seeds = [0, 1] if args.quick else list(range(10))
        ppo = result["idct_ppo"] = idct_ppo(1024 if args.quick else 50_000, seeds)
        plot_curves(
            ppo["per_seed"],
            f"{PPO_ENV}: PPO with an 8-leaf IDCT",
            RESULTS / ("train-quick_idct_ppo.png" if args.quick else "train_idct_ppo.png"),
        )
        r = ppo["ir_return"]
        print(
            f"IDCT-PPO on {PPO_ENV}, {len(seeds)} seeds x {ppo['steps']} steps: IR return "
            f"min/median/max {r['min']:.1f}/{r['median']:.1f}/{r['max']:.1f}, "
            f"{ppo['seconds_median']:.0f} s and {ppo['steps_per_second_median']:.0f} "
            f"steps/s per run (median)"
        )
    result["machine"] = {
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "load": os.getloadavg(),
    }
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
