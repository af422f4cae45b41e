"""Table 6.1 of the dissertation in this toolkit's harness: held-out accuracy (mean ± std,
min / median / max and the worst seed) of the PNT, the discretized PNT (the exported IR
policy, reference evaluator) and each baseline on the low-dim, scheduling and taxi datasets.

Every seed regenerates the dataset and retrains everything through ``icct.pnt.runs.train_run``
(the same code as ``icct pnt train``). Protocol: ``icct.pnt.runs.PROTOCOL`` (ω of a held-out
demonstrator inferred by Algorithm 4 from their earlier half, later half scored). The budget
(model size, epochs, people, seeds) is written into the results. torch runs on one thread.

The run settings in ``icct.pnt.runs`` were chosen by comparing ideas on seeds 0-3 (held-out
people included), so the table is measured on seeds from 100 on, which played no part in
those choices (``--first-seed`` to change).

Run from the repository root::

    .venv/bin/python bench/pnt.py --seeds 10          # writes bench/results/pnt.json
    .venv/bin/python bench/pnt.py --quick             # writes bench/results/pnt-quick.json
    .venv/bin/python bench/pnt.py --datasets lowdim --seeds 20 --first-seed 0 \\
        --restarts 1 --no-baselines --out pnt-lowdim-r1.json   # a settings study
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import torch

from icct.pnt.runs import PROTOCOL, settings, train_run

DATASETS = ("lowdim", "scheduling", "taxi")
# Table 6.1: (PNT, PNT interpretable, Vanilla DT, DDT) in percent, mean ± std.
DISSERTATION = {
    "lowdim": {
        "pnt": (97.30, 0.3),
        "pnt_discretized": (96.13, 2.5),
        "cart": (55.76, 1.4),
        "mlp": (55.36, 1.2),
        "kmeans_mlp": (54.23, 2.5),
        "ddt": (55.28, 1.8),
    },
    "scheduling": {
        "pnt": (96.13, 2.3),
        "pnt_discretized": (99.66, 0.5),
        "cart": (32.4, 0.7),
        "mlp": (5.00, 0.0),
        "kmeans_mlp": (5.00, 0.0),
        "ddt": (52.35, 0.7),
    },
    "taxi": {
        "pnt": (88.22, 0.6),
        "pnt_discretized": (77.73, 1.9),
        "cart": (74.90, 0.2),
        "mlp": (76.16, 0.3),
        "kmeans_mlp": (76.16, 0.3),
        "ddt": (76.70, 0.7),
    },
}
METHODS = ("pnt", "pnt_discretized", "cart", "mlp", "kmeans_mlp", "ddt")


def _row(metrics: dict[str, Any]) -> dict[str, float]:
    return {
        "pnt": metrics["accuracy"],
        "pnt_discretized": metrics["accuracy_ir"],
        **metrics["baselines"],
    }


def _summary(values: list[float]) -> dict[str, float]:
    pct = [100 * v for v in values]
    return {
        "mean": statistics.fmean(pct),
        "std": statistics.stdev(pct) if len(pct) > 1 else 0.0,
        "min": min(pct),
        "median": statistics.median(pct),
        "max": max(pct),
    }


def plot(name: str, result: dict[str, Any], out: Path) -> None:
    """The training loss per epoch of every seed (the kept restart), as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    for run in result["per_seed"]:
        worst = run["seed"] == result["worst_seed"]
        ax.plot(
            range(1, len(run["loss_history"]) + 1),
            run["loss_history"],
            color="tab:red" if worst else "tab:blue",
            alpha=1.0 if worst else 0.35,
            label=f"worst seed ({run['seed']})" if worst else None,
        )
    c = result["budget"]["config"]
    ax.set(
        xlabel="epoch",
        ylabel="training loss (NLL + MI term)",
        yscale="log",
        title=f"PNT on {name}: {len(result['per_seed'])} seeds, depth {c['depth']}, "
        f"{c['restarts']} restart(s)",
    )
    ax.legend(loc="upper right")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small datasets and budget")
    parser.add_argument(
        "--seeds", type=int, default=None, help="seeds per dataset (default 10, --quick 2)"
    )
    parser.add_argument(
        "--first-seed",
        type=int,
        default=100,
        help="first seed (default 100: none used to choose the settings)",
    )
    parser.add_argument(
        "--datasets",
        default=",".join(DATASETS),
        help="comma-separated datasets (default: all three)",
    )
    parser.add_argument(
        "--restarts",
        type=int,
        default=None,
        help="override each dataset's restarts (icct.pnt.runs.CONFIGS)",
    )
    parser.add_argument("--no-baselines", action="store_true", help="the PNT only")
    parser.add_argument("--out", help="results file name under bench/results/")
    args = parser.parse_args()
    torch.set_num_threads(1)
    seeds = args.seeds or (2 if args.quick else 10)
    names = args.datasets.split(",")
    unknown = [n for n in names if n not in DATASETS]
    if unknown:
        parser.error(f"unknown datasets: {', '.join(unknown)}")
    methods = METHODS[:2] if args.no_baselines else METHODS
    default = "pnt-quick.json" if args.quick else "pnt.json"
    out = Path(__file__).parent / "results" / (args.out or default)
    # Datasets run separately (e.g. 20 low-dim seeds, then 10 of the others) share the file.
    results: dict[str, Any] = json.loads(out.read_text())["results"] if out.exists() else {}
    for name in names:
        runs, budget = [], None
        start = time.perf_counter()
        for seed in range(args.first_seed, args.first_seed + seeds):
            with tempfile.TemporaryDirectory() as tmp:
                metrics = train_run(
                    name,
                    seed,
                    tmp,
                    quick=args.quick,
                    baselines=not args.no_baselines,
                    restarts=args.restarts,
                )
            config, sizes = settings(name, seed, args.quick, restarts=args.restarts)
            budget = {
                "config": {k: v for k, v in config.as_dict().items() if k != "seed"},
                "train_people": metrics["train_people"],
                "heldout_people": metrics["heldout_people"],
                "scored_decisions": metrics["scored_decisions"],
                "sizes": sizes,
            }
            runs.append(
                {
                    "seed": seed,
                    **_row(metrics),
                    "restart": metrics["restart"],
                    "train_seconds": metrics["train_seconds"],
                    "loss_history": metrics["loss_history"],
                }
            )
            print(
                f"{name} seed {seed}: "
                + ", ".join(f"{k} {100 * runs[-1][k]:.1f}" for k in methods)
                + f" (restart {metrics['restart']}, {metrics['train_seconds']:.0f} s)",
                file=sys.stderr,
                flush=True,
            )
        worst = min(runs, key=lambda r: r["pnt"])
        results[name] = {
            "budget": budget,
            "seconds": time.perf_counter() - start,
            "seeds": [r["seed"] for r in runs],
            "per_seed": runs,
            "worst_seed": worst["seed"],
            "measured": {m: _summary([r[m] for r in runs]) for m in methods},
            "dissertation": {m: {"mean": v[0], "std": v[1]} for m, v in DISSERTATION[name].items()},
        }
    print(
        f"{'method':<16}"
        + "".join(f"{n + ' ours: mean ± std [min/median/max] | diss.':>60}" for n in names)
    )
    for m in methods:
        cells = []
        for n in names:
            o, theirs = results[n]["measured"][m], DISSERTATION[n][m]
            cells.append(
                f"{o['mean']:5.1f} ± {o['std']:4.1f} [{o['min']:5.1f}/{o['median']:5.1f}"
                f"/{o['max']:5.1f}] | {theirs[0]:6.2f} ± {theirs[1]:3.1f}"
            )
        print(f"{m:<16}" + "".join(f"{c:>60}" for c in cells))
    for n in names:
        b, r = results[n]["budget"], results[n]
        c = b["config"]
        worst = next(x for x in r["per_seed"] if x["seed"] == r["worst_seed"])
        print(
            f"{n}: worst seed {r['worst_seed']} (PNT {100 * worst['pnt']:.1f} %, IR "
            f"{100 * worst['pnt_discretized']:.1f} %); {seeds} seeds, {b['train_people']} "
            f"training / {b['heldout_people']} held-out people, depth {c['depth']}, d "
            f"{c['embedding_dim']}, {c['epochs']} epochs ({c['pretrain_epochs']} "
            f"pre-training), {c['restarts']} restart(s), {r['seconds']:.0f} s"
        )
    out.parent.mkdir(exist_ok=True)
    for n in names:
        plot(n, results[n], out.with_name(f"{out.stem}_{n}.png"))
    out.write_text(
        json.dumps(
            {
                "protocol": PROTOCOL,
                "quick": args.quick,
                "restarts_override": args.restarts,
                "dissertation_baselines_mapping": "cart = Vanilla DT, mlp = Sammut et al., "
                "kmeans_mlp = Nikolaidis et al., ddt = DDT (Table 6.1)",
                "machine": {
                    "python": platform.python_version(),
                    "torch": torch.__version__,
                    "threads": 1,
                },
                "results": results,
            },
            indent=2,
        )
        + "\n"
    )
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
