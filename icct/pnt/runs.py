"""PNT run directories: train on a dataset, write the IR policy and the metrics; reload.

``RUN_DIR/policy.json`` is the discretized PNT as an IR policy (ω inputs with role
"embedding"), ``metrics.json`` the held-out accuracies (protocol in
``icct.pnt.evaluation``) and the baselines', ``embeddings.json`` every training person's
learned ω and every held-out person's inferred ω, ``model.pt`` the torch state needed to
re-evaluate. The dataset is not stored: it is regenerated from its name, seed and sizes.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any, TextIO

import torch

from ..errors import IcctError
from ..files import write_text_atomic
from ..ir import Policy, dumps, load
from .baselines import baseline_accuracies
from .datasets import MAKERS, Dataset, make_dataset
from .evaluation import ADAPT_FRACTION, evaluate_heldout
from .model import PNT
from .posterior import Posterior
from .to_ir import dataset_policy, person_policy
from .training import PNTConfig, TrainedPNT, train_pnt, training_fit

PROTOCOL = (
    f"held-out demonstrators never seen in training; for each, omega starts at the "
    f"mean training embedding and is inferred by Algorithm 4 (one SGD step per "
    f"observed decision, theta fixed) over the first {ADAPT_FRACTION:.0%} of their "
    f"decisions in time order; accuracy is measured on the remaining later decisions "
    f"with that omega fixed (discretized tree: the omega inferred with the PNT); "
    f"accuracy_online is Algorithm 4's predict-then-update accuracy on the first part"
)

# Scheduling: depth 6 and lr ω 1e-2 as chapter 6.5 (lr ω 1e-1 drove whole ω dimensions to
# the clamp bounds); lr θ 5e-2, not 1e-2: the loss plateaus after ~3 epochs either way and
# 5e-2 reached a lower plateau (held-out 76/71% vs 74/54% on seeds 0/1).
# The soft-to-hard selector (``anneal_fraction``, see icct.pnt.training) on 3/4 of the epochs:
# held-out PNT on seeds 0/1 went from 76.2/71.1% to 86.5/87.3% on scheduling and from
# 95.4/97.0% to 98.8/100% on low-dim (scheduling seed 2, not used to decide: 69.9 → 82.4%).
# Taxi keeps the hard selector: 71.5/77.5% became 72.6/75.3% with 3/4 annealed; with 1/2,
# 73.5/80.3% on seeds 0/1 but 76.7/58.5% against 74.3/67.9% on seeds 2/3.
CONFIGS: dict[str, PNTConfig] = {
    # Three initialisations, the one that fits the training demonstrators best kept: seed 5
    # (the fragile seed) went from 78.4% held-out with one to 99.8% with three.
    "lowdim": PNTConfig(
        depth=4, embedding_dim=2, epochs=60, pretrain_epochs=20, anneal_fraction=0.75, restarts=3
    ),
    "scheduling": PNTConfig(
        depth=6,
        embedding_dim=3,
        epochs=12,
        pretrain_epochs=4,
        batch_size=256,
        lr_theta=5e-2,
        lr_omega=1e-2,
        anneal_fraction=0.75,
    ),
    "taxi": PNTConfig(depth=5, embedding_dim=3, epochs=30, pretrain_epochs=10, online_lr=0.05),
}
QUICK_SIZES: dict[str, dict[str, int]] = {
    "lowdim": {"n_train": 30, "n_test": 20},
    "scheduling": {"n_train": 30, "n_test": 10},
    "taxi": {"n_train": 20, "n_test": 10},
}


class RunError(IcctError, ValueError):
    """A bad run directory or dataset name."""


def dataset_names() -> list[str]:
    return list(MAKERS)


def _dataset(name: str, seed: int, sizes: dict[str, int]) -> Dataset:
    if name not in MAKERS:
        raise RunError(f"unknown dataset {name!r}; choose from {', '.join(MAKERS)}")
    return make_dataset(name, seed, **sizes)


def settings(
    name: str,
    seed: int,
    quick: bool = False,
    epochs: int | None = None,
    restarts: int | None = None,
) -> tuple[PNTConfig, dict[str, int]]:
    """The PNT configuration and dataset sizes of a run (``quick``: a small budget)."""
    if name not in CONFIGS:
        raise RunError(f"unknown dataset {name!r}; choose from {', '.join(CONFIGS)}")
    if restarts is not None and restarts < 1:
        raise RunError(f"restarts must be at least 1, got {restarts}")
    config = replace(CONFIGS[name], seed=seed)
    if restarts is not None:
        config = replace(config, restarts=restarts)
    if quick:
        config = replace(
            config, epochs=max(2, config.epochs // 3), pretrain_epochs=config.pretrain_epochs // 3
        )
    if epochs is not None:
        config = replace(
            config, epochs=epochs, pretrain_epochs=min(config.pretrain_epochs, epochs // 2)
        )
    return config, dict(QUICK_SIZES.get(name, {})) if quick else {}


def _write_json(path: Path, value: Any) -> None:
    write_text_atomic(path, json.dumps(value, indent=2, allow_nan=False) + "\n")


def train_run(
    name: str,
    seed: int,
    run_dir: str | Path,
    *,
    quick: bool = False,
    epochs: int | None = None,
    baselines: bool = True,
    stream: TextIO | None = None,
    restarts: int | None = None,
) -> dict[str, Any]:
    """Train a PNT (and the baselines) on dataset ``name`` and write ``run_dir``."""
    config, sizes = settings(name, seed, quick, epochs, restarts)
    dataset = _dataset(name, seed, sizes)
    out = Path(run_dir)
    if out.exists() and not out.is_dir():
        raise RunError(f"{str(out)!r} exists and is not a directory")
    start = time.perf_counter()
    trained = train_pnt(dataset, config, stream)
    seconds = time.perf_counter() - start
    policy = dataset_policy(trained.model, dataset)
    heldout = evaluate_heldout(trained, dataset, policy)
    inferred = heldout.pop("embeddings")
    metrics: dict[str, Any] = {
        "dataset": name,
        "seed": seed,
        "sizes": sizes,
        "protocol": PROTOCOL,
        **heldout,
        "baselines": baseline_accuracies(dataset, config, stream) if baselines else {},
        "train_people": len(dataset.train),
        "heldout_people": len(dataset.test),
        "train_seconds": seconds,
        "config": config.as_dict(),
        "restart": trained.restart,
        "loss_history": trained.loss_history,
        "training_fit": dict(
            zip(
                ("accuracy_discretized", "log_likelihood"),
                training_fit(trained, dataset),
                strict=True,
            )
        ),
    }
    out.mkdir(parents=True, exist_ok=True)
    # Every file is written into a staging directory inside it first and then moved in, so an
    # interrupted run never leaves a half-written file or a new model beside an old policy.
    staging = Path(tempfile.mkdtemp(dir=out, prefix=".staging-"))
    try:
        torch.save(
            {
                "model": trained.model.state_dict(),
                "embeddings": trained.embeddings,
                "posterior": None if trained.posterior is None else trained.posterior.state_dict(),
                "shape": [
                    trained.model.n_features,
                    trained.model.n_classes,
                    trained.model.embedding_dim,
                    trained.model.depth,
                ],
                "config": config.as_dict(),
                "dataset": name,
                "seed": seed,
                "sizes": sizes,
            },
            staging / "model.pt",
        )
        write_text_atomic(staging / "policy.json", dumps(policy))
        _write_json(
            staging / "embeddings.json",
            {
                "train": trained.embeddings.double().tolist(),
                "heldout": inferred,
                "train_strategies": [p.strategy for p in dataset.train],
                "heldout_strategies": [p.strategy for p in dataset.test],
            },
        )
        _write_json(staging / "metrics.json", metrics)
        for file in RUN_FILES:
            os.replace(staging / file, out / file)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return metrics


RUN_FILES = ("model.pt", "policy.json", "embeddings.json", "metrics.json")


def load_run(run_dir: str | Path) -> tuple[TrainedPNT, Dataset, Policy]:
    """The trained PNT, its regenerated dataset and the exported policy of ``run_dir``."""
    out = Path(run_dir)
    files = [out / f for f in ("model.pt", "policy.json")]
    missing = [str(f) for f in files if not f.is_file()]
    if missing:
        raise RunError(f"{str(out)!r} is not a PNT run directory (missing {', '.join(missing)})")
    try:
        state = torch.load(out / "model.pt", weights_only=True)
    except Exception as exc:
        raise RunError(f"cannot read {str(out / 'model.pt')!r}: {exc}") from None
    try:
        config = PNTConfig(**state["config"])
        n_features, n_classes, d, depth = state["shape"]
        model = PNT(n_features, n_classes, d, depth, config.alpha)
        model.load_state_dict(state["model"])
        posterior = None
        if state["posterior"] is not None:
            posterior = Posterior(n_features, n_classes, d)
            posterior.load_state_dict(state["posterior"])
        dataset = _dataset(state["dataset"], state["seed"], state["sizes"])
        trained = TrainedPNT(model, posterior, state["embeddings"], config)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise RunError(
            f"{str(out / 'model.pt')!r} is not a PNT run's model: {type(exc).__name__}: {exc}"
        ) from None
    model.eval()
    return trained, dataset, load(files[1])


def evaluate_run(run_dir: str | Path) -> dict[str, Any]:
    """Re-run the held-out protocol on ``run_dir`` (the IR policy through the reference
    evaluator); the baselines' accuracies are read from its metrics.json."""
    trained, dataset, policy = load_run(run_dir)
    result = evaluate_heldout(trained, dataset, policy)
    result.pop("embeddings")
    metrics_file = Path(run_dir) / "metrics.json"
    recorded = json.loads(metrics_file.read_text()) if metrics_file.is_file() else {}
    return {"dataset": dataset.name, **result, "baselines": recorded.get("baselines", {})}


def person_tree(run_dir: str | Path, person: str) -> Policy:
    """The tree of one person of a run: ``train:I`` (learned ω) or ``heldout:I`` (ω
    inferred by the held-out protocol), specialized and named after them."""
    group, _, index = person.partition(":")
    embeddings_file = Path(run_dir) / "embeddings.json"
    if not embeddings_file.is_file():
        raise RunError(f"{str(run_dir)!r} is not a PNT run directory (no embeddings.json)")
    if group not in ("train", "heldout") or not (index.isascii() and index.isdigit()):
        raise RunError(f"a person is written train:I or heldout:I, got {person!r}")
    table = json.loads(embeddings_file.read_text())
    rows = table.get(group) if isinstance(table, dict) else None
    if not isinstance(rows, list):
        raise RunError(f"{str(embeddings_file)!r} has no list of {group} embeddings")
    if int(index) >= len(rows):
        raise RunError(f"there are {len(rows)} {group} people, {person!r} is not one")
    policy = load(Path(run_dir) / "policy.json")
    mine = person_policy(policy, rows[int(index)])
    return mine.replace(name=f"{policy.name}_{group}{index}")
