"""Table 6.1 of the dissertation in this toolkit's harness: held-out accuracy (mean ± std
over seeds) of the PNT, the discretized PNT (the exported IR policy, reference evaluator)
and each baseline on the low-dim, scheduling and taxi datasets.

Every seed regenerates the dataset and retrains everything through ``icct.pnt.runs.train_run``
(the same code as ``icct pnt train``). Protocol: ``icct.pnt.runs.PROTOCOL`` (ω of a held-out
demonstrator inferred by Algorithm 4 from their earlier half, later half scored). The budget
(model size, epochs, people, seeds) is written into the results. torch runs on one thread.

The run settings in ``icct.pnt.runs`` were chosen by comparing ideas on seeds 0-3 (held-out
people included), so the table is measured on seeds from 100 on, which played no part in
those choices (``--first-seed`` to change).

Run from the repository root::

    .venv/bin/python bench/pnt.py           # writes bench/results/pnt.json
    .venv/bin/python bench/pnt.py --quick   # writes bench/results/pnt-quick.json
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
    "lowdim": {"pnt": (97.30, 0.3), "pnt_discretized": (96.13, 2.5), "cart": (55.76, 1.4),
               "mlp": (55.36, 1.2), "kmeans_mlp": (54.23, 2.5), "ddt": (55.28, 1.8)},
    "scheduling": {"pnt": (96.13, 2.3), "pnt_discretized": (99.66, 0.5), "cart": (32.4, 0.7),
                   "mlp": (5.00, 0.0), "kmeans_mlp": (5.00, 0.0), "ddt": (52.35, 0.7)},
    "taxi": {"pnt": (88.22, 0.6), "pnt_discretized": (77.73, 1.9), "cart": (74.90, 0.2),
             "mlp": (76.16, 0.3), "kmeans_mlp": (76.16, 0.3), "ddt": (76.70, 0.7)},
}
METHODS = ("pnt", "pnt_discretized", "cart", "mlp", "kmeans_mlp", "ddt")


def _row(metrics: dict[str, Any]) -> dict[str, float]:
    return {"pnt": metrics["accuracy"], "pnt_discretized": metrics["accuracy_ir"],
            **metrics["baselines"]}


def _summary(values: list[float]) -> dict[str, float]:
    pct = [100 * v for v in values]
    return {"mean": statistics.fmean(pct), "std": statistics.stdev(pct) if len(pct) > 1 else 0.0}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small datasets and budget")
    parser.add_argument("--seeds", type=int, default=None, help="seeds per dataset")
    parser.add_argument("--first-seed", type=int, default=100,
                        help="first seed (default 100: none used to choose the settings)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    seeds = args.seeds or (2 if args.quick else 3)
    results: dict[str, Any] = {}
    for name in DATASETS:
        runs, budget = [], None
        start = time.perf_counter()
        for seed in range(args.first_seed, args.first_seed + seeds):
            with tempfile.TemporaryDirectory() as tmp:
                metrics = train_run(name, seed, tmp, quick=args.quick)
            config, sizes = settings(name, seed, args.quick)
            budget = {"config": {k: v for k, v in config.as_dict().items() if k != "seed"},
                      "train_people": metrics["train_people"],
                      "heldout_people": metrics["heldout_people"],
                      "scored_decisions": metrics["scored_decisions"], "sizes": sizes}
            runs.append(_row(metrics))
            print(f"{name} seed {seed}: " + ", ".join(f"{k} {100 * v:.1f}"
                                                     for k, v in runs[-1].items()),
                  file=sys.stderr)
        results[name] = {"budget": budget, "seconds": time.perf_counter() - start,
                         "per_seed": runs,
                         "measured": {m: _summary([r[m] for r in runs]) for m in METHODS},
                         "dissertation": {m: {"mean": v[0], "std": v[1]}
                                          for m, v in DISSERTATION[name].items()}}
    print(f"{'method':<16}" + "".join(f"{n + ' (ours | diss.)':>34}" for n in DATASETS))
    for m in METHODS:
        cells = []
        for n in DATASETS:
            ours, theirs = results[n]["measured"][m], DISSERTATION[n][m]
            cells.append(f"{ours['mean']:6.1f} ± {ours['std']:4.1f} | "
                         f"{theirs[0]:6.2f} ± {theirs[1]:3.1f}")
        print(f"{m:<16}" + "".join(f"{c:>34}" for c in cells))
    for n in DATASETS:
        b = results[n]["budget"]
        c = b["config"]
        print(f"budget {n}: {seeds} seeds, {b['train_people']} training / "
              f"{b['heldout_people']} held-out people, depth {c['depth']}, d {c['embedding_dim']}"
              f", {c['epochs']} epochs ({c['pretrain_epochs']} pre-training), "
              f"{results[n]['seconds']:.0f} s")
    out = Path(__file__).parent / "results" / ("pnt-quick.json" if args.quick else "pnt.json")
    out.write_text(json.dumps({
        "protocol": PROTOCOL, "seeds": list(range(args.first_seed, args.first_seed + seeds)),
        "quick": args.quick,
        "dissertation_baselines_mapping": "cart = Vanilla DT, mlp = Sammut et al., "
        "kmeans_mlp = Nikolaidis et al., ddt = DDT (Table 6.1)",
        "machine": {"python": platform.python_version(), "torch": torch.__version__,
                    "threads": 1},
        "results": results}, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
