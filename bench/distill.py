"""Distillation (``icct distill``) over seeds: the fraction of the expert's return a small
tree keeps, next to Table 7.1 of the dissertation.

Benchmarks (the issue's): InvertedPendulum with a 4-leaf tree, from an SAC MLP expert
trained here (``icct train --actor mlp``, cached under build/experts/); LunarLanderContinuous
with 8 leaves, from Gymnasium's heuristic controller (``bench.experts:lunar_lander``);
LaneKeeping with 16 leaves, from a proportional lane keeper (``bench.experts:lane_keeping``).
All trees have 2-feature leaves. Each seed runs ``icct.train.distill.distill_run`` (the code of
``icct distill``) with the benchmark's settings; per seed the expert's and the IR policy's
returns on the same evaluation episodes (seeds 10000+), the float64 torch tree's, the wall
time of the DAgger loop, and the validation return after every round (the learning curve,
one PNG per benchmark). The distillation settings were fixed before these seeds were run
(seeds 100+ report; seed 0 was used while writing the code).

The dissertation's numbers are reinforcement learning (ICCT-2-feature) or DAgger into a
CART tree (DT w/ DAgger) from an MLP trained by SAC (MLP-Max), 5 seeds; the fraction shown
is their mean over MLP-Max's mean. Its lane keeping episodes are about 500 steps long,
icct/LaneKeeping-v0's 200, so compare fractions, not returns.

Run from the repository root::

    .venv/bin/python bench/distill.py [--benchmarks pendulum,lunar,lane] [--seeds 10]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

# bench/envs.py would shadow the ``envs`` package that icct.train imports: the repository first.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch

from icct.demo import STOP_RETURNS
from icct.recipe import DistillConfig, TrainConfig
from icct.train import train_run
from icct.train.distill import distill_run

RESULTS = Path(__file__).parent / "results"
EXPERTS = Path(__file__).resolve().parents[1] / "build" / "experts"

# Table 7.1: (leaves, mean return) of DT w/ DAgger, ICCT-2-feature and MLP-Max.
BENCHMARKS: dict[str, dict[str, Any]] = {
    "pendulum": {
        "env": "icct/InvertedPendulum-v5",
        "leaves": 4,
        "expert": "sac-mlp",
        "iterations": 4,
        "samples": 4000,
        # chosen on seeds 0-9 (kept >= 95 %): 1 restart and 3 validation episodes on 7 of
        # 10 seeds, 3 restarts and 5 episodes on 8, 5 and 5 on 9
        "restarts": 5,
        "validation_episodes": 5,
        "dissertation": {
            "dt_dagger": (32, 776.6),
            "icct_2_feature": (4, 1000.0),
            "mlp_max": (None, 1000.0),
        },
    },
    "lunar": {
        "env": "icct/LunarLanderContinuous-v3",
        "leaves": 8,
        "expert": "bench.experts:lunar_lander",
        "iterations": 4,
        "samples": 10_000,
        "dissertation": {
            "dt_dagger": (32, 184.7),
            "icct_2_feature": (8, 258.4),
            "mlp_max": (None, 298.5),
        },
    },
    "lane": {
        "env": "icct/LaneKeeping-v0",
        "leaves": 16,
        "expert": "bench.experts:lane_keeping",
        "iterations": 4,
        "samples": 4000,
        "dissertation": {
            "dt_dagger": (16, 395.2),
            "icct_2_feature": (16, 458.5),
            "mlp_max": (None, 478.2),
        },
    },
}
EXPERT_STEPS = 20_000


def sac_expert(env_id: str) -> str:
    """An SAC MLP expert for ``env_id`` (trained once with the recipe's SAC settings, the
    best validated checkpoint kept, stopped once it balances the pendulum)."""
    run = EXPERTS / env_id.replace("/", "_")
    if not (run / "model.zip").is_file():
        print(f"training the SAC MLP expert for {env_id} ({EXPERT_STEPS} steps)", flush=True)
        train_run(
            TrainConfig(
                env_id,
                actor="mlp",
                steps=EXPERT_STEPS,
                seed=0,
                stop_return=STOP_RETURNS.get(env_id),
            ),
            run,
            stream=None,
        )
    return str(run / "model.zip")


def _mean(values: list[float]) -> float:
    return sum(values) / len(values)


def run_benchmark(name: str, seeds: list[int], overrides: dict[str, int | None]) -> dict[str, Any]:
    """Every seed of one benchmark; ``overrides`` replaces its restarts or validation
    episodes (tuning runs)."""
    spec = {**BENCHMARKS[name], **{k: v for k, v in overrides.items() if v}}
    expert = sac_expert(spec["env"]) if spec["expert"] == "sac-mlp" else spec["expert"]
    rows = []
    for seed in seeds:
        config = DistillConfig(
            spec["env"],
            expert,
            leaves=spec["leaves"],
            features=2,
            seed=seed,
            iterations=spec["iterations"],
            samples=spec["samples"],
            restarts=spec.get("restarts", 1),
            validation_episodes=spec.get("validation_episodes", 3),
        )
        with tempfile.TemporaryDirectory() as tmp:
            summary = distill_run(config, Path(tmp) / "run", stream=None)
        final = summary["final"]
        rows.append(
            {
                "seed": seed,
                "expert": final["expert"],
                "ir": final["ir"],
                "torch_float64": final["torch"],
                "kept": final["kept"],
                "near_threshold_steps": final["near_threshold_steps"],
                "distill_seconds": summary["distill_seconds"],
                "labelled_states": summary["labelled_states"],
                "best_round": summary["best_round"],
                "rounds": [
                    {k: e[k] for k in ("step", "samples", "mean", "loss", "fit")}
                    for e in summary["evaluations"]
                ],
            }
        )
        r = rows[-1]
        print(
            f"{name} seed {seed}: expert {_mean(r['expert']):.1f}, IR {_mean(r['ir']):.1f} "
            f"({r['kept']:.1%} kept), {r['distill_seconds']:.0f} s, best round "
            f"{r['best_round']}",
            flush=True,
        )
    kept = [r["kept"] for r in rows if r["kept"] is not None]
    diss = spec["dissertation"]
    return {
        "settings": {k: v for k, v in spec.items() if k != "dissertation"},
        "expert": expert,
        "per_seed": rows,
        "kept": {"min": min(kept), "median": statistics.median(kept), "max": max(kept)},
        "ir_return": _spread([_mean(r["ir"]) for r in rows]),
        "expert_return": _spread([_mean(r["expert"]) for r in rows]),
        "seconds": _spread([r["distill_seconds"] for r in rows]),
        "torch_equals_ir": all(r["torch_float64"] == r["ir"] for r in rows),
        "dissertation": {
            k: {"leaves": lv, "return": ret, "fraction_of_mlp_max": ret / diss["mlp_max"][1]}
            for k, (lv, ret) in diss.items()
        },
    }


def _spread(values: list[float]) -> dict[str, float]:
    return {"min": min(values), "median": statistics.median(values), "max": max(values)}


def plot(name: str, result: dict[str, Any], out: Path) -> None:
    """Validation return after each DAgger round, one line per seed, the expert's median."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    for row in result["per_seed"]:
        ax.plot(
            [r["step"] for r in row["rounds"]],
            [r["mean"] for r in row["rounds"]],
            color="tab:blue",
            alpha=0.4,
            marker=".",
        )
    ax.axhline(
        result["expert_return"]["median"],
        color="black",
        linestyle="--",
        label="expert (median over seeds)",
    )
    spec = result["settings"]
    ax.set(
        xlabel="DAgger round",
        ylabel="validation return (IR policy)",
        title=f"{spec['env']}: {spec['leaves']}-leaf tree, {len(result['per_seed'])} seeds",
    )
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--benchmarks", default=",".join(BENCHMARKS))
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--first-seed", type=int, default=100)
    parser.add_argument("--restarts", type=int, help="fits per DAgger round (tuning)")
    parser.add_argument("--validation-episodes", type=int, help="episodes that pick a fit (tuning)")
    parser.add_argument("--out", type=Path, default=RESULTS / "distill.json")
    args = parser.parse_args()
    overrides = {
        "restarts": args.restarts,
        "validation_episodes": args.validation_episodes,
    }
    torch.set_num_threads(1)
    names = args.benchmarks.split(",")
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        parser.error(f"unknown benchmarks: {', '.join(unknown)}")
    RESULTS.mkdir(exist_ok=True)
    out = args.out
    results = json.loads(out.read_text()).get("results", {}) if out.exists() else {}
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    for name in names:
        results[name] = run_benchmark(name, seeds, overrides)
        plot(name, results[name], out.with_name(f"{out.stem}_{name}.png"))
        out.write_text(
            json.dumps(
                {
                    "results": results,
                    "machine": {
                        "cpus": os.cpu_count(),
                        "python": platform.python_version(),
                        "torch": torch.__version__,
                        "threads": 1,
                    },
                },
                indent=2,
            )
            + "\n"
        )
    print(
        f"{'benchmark':<10} {'leaves':>6} {'expert':>16} {'IR min/med/max':>24} "
        f"{'kept min/med/max':>20} {'s (median)':>10}  dissertation (fraction of MLP-Max)"
    )
    for name in names:
        r = results[name]
        d = r["dissertation"]
        e, ir, k = r["expert_return"], r["ir_return"], r["kept"]
        print(
            f"{name:<10} {r['settings']['leaves']:>6} {e['median']:>16.1f} "
            f"{ir['min']:>7.1f}/{ir['median']:.1f}/{ir['max']:.1f} "
            f"{k['min']:>7.1%}/{k['median']:.1%}/{k['max']:.1%} "
            f"{r['seconds']['median']:>10.0f}  DT w/ DAgger {d['dt_dagger']['leaves']} leaves "
            f"{d['dt_dagger']['fraction_of_mlp_max']:.1%}, ICCT-2 "
            f"{d['icct_2_feature']['leaves']} leaves "
            f"{d['icct_2_feature']['fraction_of_mlp_max']:.1%}"
        )
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
