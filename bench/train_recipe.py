"""Why the 4-leaf, 2-feature ICCT learns the pendulum slower than SB3's MLP actor, and the
recipe that fixes it: controlled SAC runs on icct/InvertedPendulum-v5, one change at a time.

Each variant is the previous defaults of ``icct train`` (``BASE``) with the settings it
names changed; every run goes through ``icct.train.train_run`` (the code of ``icct train``),
and per run records the evaluation curve (deterministic float32 model), the final returns
of the IR policy (reference evaluator) and of the float64 copy of the tree, the first step
whose evaluation mean reached ``TARGET``, and the wall time. Stages:

- ``screen``: every variant on the screening seeds 100-102 (short runs): what each change
  does. The recipe is chosen from these runs only.
- ``confirm``: the chosen recipe (``icct.recipe.TrainConfig``'s defaults) on seeds 0-9,
  which played no part in choosing it, with the full 20k-step budget;
- ``mlp``: SB3's MLP actor ([256, 256]) with the same SAC settings, seeds 0-2, beside it.

``make demo`` is the recipe stopped at the pendulum's cap (``--stop-return 1000``): the
confirm stage's wall time to the stop is the demo's training time.

Results are appended to ``bench/results/train_recipe.json`` after every run (a stopped
stage resumes where it stopped); ``--table`` rewrites ``bench/results/train_recipe.md``
from it. torch runs on one thread.

Run from the repository root::

    .venv/bin/python bench/train_recipe.py --stage screen [--variants a,b] [--seeds 100,101]
    .venv/bin/python bench/train_recipe.py --stage confirm
    .venv/bin/python bench/train_recipe.py --table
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

from icct.recipe import TrainConfig
from icct.train import train_run

ENV = "icct/InvertedPendulum-v5"
TARGET = 950.0
RESULTS = Path(__file__).parent / "results"
OUT = RESULTS / "train_recipe.json"
SCREEN_SEEDS = (100, 101, 102)
REPORT_SEEDS = tuple(range(10))

# The defaults of icct train before this study (and of the reference scripts where they
# have one: lr 5e-4, tau 0.01, gamma 0.99, [256, 256] critic, per-node alpha 1).
BASE: dict[str, Any] = {
    "learning_rate": 5e-4,
    "batch_size": 256,
    "learning_starts": 1000,
    "leaf_lr": None,
    "node_lr": None,
    "alpha_init": 1.0,
    "argmax_tau": 1.0,
    "credit": "chosen",
    "split_init": "random",
    "log_std": "leaf",
    "critic": (256, 256),
    "gradient_steps": 1,
    "ent_coef_init": 1.0,
    "target_entropy": None,
    "keep_best": False,
    "stop_return": None,
}

# name: (what it tests, the changed settings)
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "base": ("the previous defaults", {}),
    "leaf_lr_x10": ("leaf controllers learn 10x faster (5e-3)", {"leaf_lr": 5e-3}),
    "actor_lr_x10": ("the whole actor learns 10x faster", {"leaf_lr": 5e-3, "node_lr": 5e-3}),
    "leaf_lr_x30": ("leaf controllers at 1.5e-2", {"leaf_lr": 1.5e-2}),
    "alpha_10": (
        "steeper nodes at the start (alpha 10): sharper routing gradients",
        {"alpha_init": 10.0},
    ),
    "argmax_tau_0.1": ("straight-through softmaxes at temperature 0.1", {"argmax_tau": 0.1}),
    "argmax_tau_10": ("straight-through softmaxes at temperature 10", {"argmax_tau": 10.0}),
    "log_std_shared": ("one log-std for the whole tree", {"log_std": "shared"}),
    "critic_64": ("a [64, 64] critic", {"critic": (64, 64)}),
    "utd_2": ("two updates per environment step", {"gradient_steps": 2}),
    "batch_128": ("batch 128", {"batch_size": 128}),
    "batch_1024": ("batch 1024 (the reference scripts')", {"batch_size": 1024}),
    "starts_5000": ("5000 random steps first", {"learning_starts": 5000}),
    "ent_init_0.1": ("entropy coefficient starts at 0.1", {"ent_coef_init": 0.1}),
    "target_entropy_-3": ("a lower entropy target (-3)", {"target_entropy": -3.0}),
    "credit_all": ("every leaf coefficient learns, by its softmax share", {"credit": "all"}),
    "median_splits": (
        "thresholds at the medians of the random steps' states",
        {"split_init": "median"},
    ),
    "median_leaf_lr_x10": (
        "median thresholds, leaf controllers at 5e-3",
        {"split_init": "median", "leaf_lr": 5e-3},
    ),
    # combinations of the single changes that helped on the screening seeds
    "fast_credit_all": (
        "fast, every leaf coefficient learns",
        {"leaf_lr": 5e-3, "node_lr": 5e-3, "ent_coef_init": 0.1, "credit": "all"},
    ),
    "fast_utd2_critic64": (
        "fast, two updates per step, a [64, 64] critic",
        {
            "leaf_lr": 5e-3,
            "node_lr": 5e-3,
            "ent_coef_init": 0.1,
            "gradient_steps": 2,
            "critic": (64, 64),
        },
    ),
    "fast_utd4_critic64": (
        "fast, four updates per step, a [64, 64] critic",
        {
            "leaf_lr": 5e-3,
            "node_lr": 5e-3,
            "ent_coef_init": 0.1,
            "gradient_steps": 4,
            "critic": (64, 64),
        },
    ),
    "fast_utd2_best": (
        "fast, two updates per step, the best validated tree kept",
        {
            "leaf_lr": 5e-3,
            "node_lr": 5e-3,
            "ent_coef_init": 0.1,
            "gradient_steps": 2,
            "keep_best": True,
        },
    ),
    "fast_utd2_c64_best": (
        "fast, two updates per step, [64, 64] critic, best kept",
        {
            "leaf_lr": 5e-3,
            "node_lr": 5e-3,
            "ent_coef_init": 0.1,
            "gradient_steps": 2,
            "critic": (64, 64),
            "keep_best": True,
        },
    ),
    "fast_utd4_c64_best": (
        "fast, four updates per step, [64, 64] critic, best kept",
        {
            "leaf_lr": 5e-3,
            "node_lr": 5e-3,
            "ent_coef_init": 0.1,
            "gradient_steps": 4,
            "critic": (64, 64),
            "keep_best": True,
        },
    ),
    "fast_median": (
        "fast, median thresholds",
        {"leaf_lr": 5e-3, "node_lr": 5e-3, "ent_coef_init": 0.1, "split_init": "median"},
    ),
    "fast_median_credit": (
        "fast, median thresholds, every leaf coefficient learns",
        {
            "leaf_lr": 5e-3,
            "node_lr": 5e-3,
            "ent_coef_init": 0.1,
            "split_init": "median",
            "credit": "all",
        },
    ),
    "fast": (
        "actor lr x10 and entropy coefficient from 0.1",
        {"leaf_lr": 5e-3, "node_lr": 5e-3, "ent_coef_init": 0.1},
    ),
    "fast_utd2": (
        "fast, two updates per step",
        {"leaf_lr": 5e-3, "node_lr": 5e-3, "ent_coef_init": 0.1, "gradient_steps": 2},
    ),
    "fast_critic64": (
        "fast with a [64, 64] critic",
        {"leaf_lr": 5e-3, "node_lr": 5e-3, "ent_coef_init": 0.1, "critic": (64, 64)},
    ),
}


def _config(
    settings: dict[str, Any],
    seed: int,
    steps: int,
    eval_every: int,
    eval_episodes: int,
    actor: str = "tree",
) -> TrainConfig:
    return TrainConfig(
        ENV,
        "sac",
        leaves=4,
        features=2,
        steps=steps,
        seed=seed,
        eval_every=eval_every,
        eval_episodes=eval_episodes,
        actor=actor,
        **settings,
    )


def run_one(config: TrainConfig) -> dict[str, Any]:
    """One training run and what the study records of it."""
    with tempfile.TemporaryDirectory() as tmp:
        summary = train_run(config, Path(tmp) / "run", stream=None)
        policy = (
            json.loads((Path(tmp) / "run" / "policy.json").read_text())
            if config.actor == "tree"
            else None
        )
    curve = [(e["step"], e["mean"]) for e in summary["evaluations"]]
    final = summary["final"]
    row = {
        "seed": config.seed,
        "curve": curve,
        "train_seconds": summary["train_seconds"],
        "steps_trained": summary["steps_trained"],
        "kept_step": summary["kept_step"],
        "policy": policy,
        "steps_per_second": summary["env_steps_per_second"],
        "first_step_at_target": next((s for s, m in curve if m >= TARGET), None),
        "final_float32": final["torch_float32"],
    }
    if "ir" in final:
        row.update(
            final_ir=final["ir"],
            final_float64=final["torch"],
            near_threshold_steps=final["near_threshold_steps"],
        )
    return row


def _same_run(row: dict[str, Any], key: dict[str, Any]) -> bool:
    """Whether ``row`` is the run ``key`` names (settings a row predates count as BASE's)."""
    base = {k: list(v) if isinstance(v, tuple) else v for k, v in BASE.items()}
    return all(row.get(k) == v for k, v in key.items() if k != "settings") and {
        **base,
        **row["settings"],
    } == {**base, **key["settings"]}


def _load(out: Path) -> dict[str, Any]:
    return json.loads(out.read_text()) if out.exists() else {"runs": []}


def _save(result: dict[str, Any], out: Path) -> None:
    RESULTS.mkdir(exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=2) + "\n")
    os.replace(tmp, out)


def _recipe_settings() -> dict[str, Any]:
    defaults = TrainConfig(ENV)
    return {k: getattr(defaults, k) for k in BASE}


def plan(
    stage: str, variants: list[str], seeds: list[int] | None, steps: int | None
) -> list[tuple[str, str, dict[str, Any], int, int, str]]:
    """(stage, variant, settings, seed, steps, actor) of every run of the stage."""
    if stage == "screen":
        return [
            (stage, v, {**BASE, **VARIANTS[v][1]}, s, steps or 10_000, "tree")
            for v in variants
            for s in (seeds or SCREEN_SEEDS)
        ]
    recipe = _recipe_settings()
    if stage == "confirm":
        return [
            (stage, "recipe", recipe, s, steps or 20_000, "tree") for s in (seeds or REPORT_SEEDS)
        ]
    if stage == "mlp":
        return [
            (stage, "mlp_actor", recipe, s, steps or 20_000, "mlp")
            for s in (seeds or REPORT_SEEDS[:3])
        ]
    raise ValueError(f"unknown stage {stage!r}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stage", choices=("screen", "confirm", "mlp"))
    parser.add_argument(
        "--variants",
        default=",".join(VARIANTS),
        help="comma-separated variant names (screen stage)",
    )
    parser.add_argument("--seeds", help="comma-separated seeds (default: the stage's)")
    parser.add_argument("--steps", type=int, help="steps per run (default: the stage's)")
    parser.add_argument(
        "--stop-return", type=float, help="stop a run once its validation mean reaches this"
    )
    parser.add_argument("--eval-every", type=int, default=2000)
    parser.add_argument("--eval-episodes", type=int, default=3)
    parser.add_argument("--table", action="store_true", help="rewrite the markdown table")
    parser.add_argument(
        "--out",
        type=Path,
        default=OUT,
        help="results file (default: "
        "bench/results/train_recipe.json; a second process running other "
        "seeds at the same time needs its own, merged with --merge)",
    )
    parser.add_argument(
        "--merge",
        type=Path,
        nargs="+",
        default=[],
        metavar="FILE",
        help="add the runs of these results files to --out",
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    result = _load(args.out)
    for other in args.merge:
        result["runs"] += [r for r in _load(other)["runs"] if r not in result["runs"]]
        result.setdefault("machine", _load(other).get("machine"))
        _save(result, args.out)
    if args.stage:
        variants = args.variants.split(",")
        unknown = [v for v in variants if v not in VARIANTS]
        if unknown:
            parser.error(f"unknown variants: {', '.join(unknown)}")
        seeds = [int(s) for s in args.seeds.split(",")] if args.seeds else None
        for stage, name, settings, seed, steps, actor in plan(
            args.stage, variants, seeds, args.steps
        ):
            if args.stop_return is not None:
                settings = {**settings, "stop_return": args.stop_return}
            key = {
                "stage": stage,
                "variant": name,
                "seed": seed,
                "steps": steps,
                "settings": {
                    k: list(v) if isinstance(v, tuple) else v for k, v in settings.items()
                },
                "eval_every": args.eval_every,
                "eval_episodes": args.eval_episodes,
            }
            if any(_same_run(r, key) for r in result["runs"]):
                continue
            config = _config(settings, seed, steps, args.eval_every, args.eval_episodes, actor)
            row = {**key, **run_one(config), "load": os.getloadavg()}
            result["runs"].append(row)
            result["machine"] = {
                "cpus": os.cpu_count(),
                "python": platform.python_version(),
                "torch": torch.__version__,
                "threads": 1,
            }
            _save(result, args.out)
            ir = row.get("final_ir", row["final_float32"])
            print(
                f"{stage} {name} seed {seed}: final {statistics.mean(ir):.0f}, "
                f"{TARGET:.0f} first at {row['first_step_at_target']}, "
                f"{row['train_seconds']:.0f} s",
                flush=True,
            )
    if args.table:
        (RESULTS / "train_recipe.md").write_text(table(result))
        print(f"wrote {RESULTS / 'train_recipe.md'}")
        if any(r["stage"] in ("confirm", "mlp") for r in result["runs"]):
            plot_confirm(result, RESULTS / "train_recipe_confirm.png")
            print(f"wrote {RESULTS / 'train_recipe_confirm.png'}")
    return 0


def plot_confirm(result: dict[str, Any], out: Path) -> None:
    """Validation return against steps of every confirm run (the tree) and mlp run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 3.8), dpi=100)
    for stage, color, label in (
        ("confirm", "tab:blue", "ICCT, the recipe"),
        ("mlp", "tab:orange", "SB3 MLP actor, same SAC settings"),
    ):
        rows = [r for r in result["runs"] if r["stage"] == stage]
        for i, r in enumerate(rows):
            steps, means = zip(*r["curve"], strict=True)
            ax.plot(
                steps,
                means,
                color=color,
                alpha=0.45,
                marker=".",
                label=f"{label} ({len(rows)} seeds)" if i == 0 else None,
            )
    ax.axhline(TARGET, color="black", linestyle=":", label=f"target {TARGET:.0f}")
    ax.set(
        xlabel="environment steps",
        ylabel="validation return (3 episodes)",
        title=f"{ENV}: 4-leaf, 2-feature ICCT (runs stop at 1000)",
    )
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def _stats(values: list[float]) -> str:
    return (
        f"{min(values):.0f} / {statistics.median(values):.0f} / {max(values):.0f}"
        if values
        else "-"
    )


def table(result: dict[str, Any]) -> str:
    """The markdown summary: one row per (stage, variant)."""
    lines = []
    groups: dict[tuple[str, str, int, float | None], list[dict[str, Any]]] = {}
    for r in result["runs"]:
        stop = r["settings"].get("stop_return")
        groups.setdefault((r["stage"], r["variant"], r["steps"], stop), []).append(r)
    lines += [
        "| stage | variant | what changed | seeds | steps | final return min / median "
        f"/ max | seeds >= {TARGET:.0f} | first step at >= {TARGET:.0f} (median) | "
        "steps/s (median) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for (stage, name, steps, stop), rows in groups.items():
        finals = [statistics.mean(r.get("final_ir", r["final_float32"])) for r in rows]
        reached = [r["first_step_at_target"] for r in rows]
        hit = [s for s in reached if s is not None]
        first = f"{statistics.median(hit):.0f} ({len(hit)} reached)" if hit else "never"
        what = (
            VARIANTS[name][0]
            if name in VARIANTS
            else {
                "recipe": "the recipe (icct train's defaults)",
                "mlp_actor": "SB3's MLP actor [256, 256], same SAC settings",
            }.get(name, name)
        )
        if stop is not None:
            what += f", stopped at the first validation mean >= {stop:.0f}"
        lines.append(
            f"| {stage} | {name} | {what} | {','.join(str(r['seed']) for r in rows)} "
            f"| {steps} | {_stats(finals)} | {sum(f >= TARGET for f in finals)}/"
            f"{len(rows)} | {first} | "
            f"{statistics.median(r['steps_per_second'] for r in rows):.0f} |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
