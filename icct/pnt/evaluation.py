"""The held-out protocol: infer a new person's ω from their earlier decisions, score the later.

For every held-out demonstrator (never seen in training) the first ``adapt_fraction`` of
their decisions, in time order, are the inference set: Algorithm 4 runs over them from the
mean training embedding (``accuracy_online`` is its predict-then-update accuracy there). The
remaining, later decisions are the scoring set: the PNT, the discretized PNT and the IR
policy (the reference evaluator) predict them with the inferred ω held fixed. As the
dissertation does (Table 6.1, footnote 1), the discretized tree uses the ω inferred with the
undiscretized PNT. Baselines are scored on the same later decisions.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..ir import Policy, evaluate
from .adaptation import adapt_online, predict, with_embedding
from .datasets.base import Dataset, Person
from .samples import decide, decision_rows
from .training import TrainedPNT

ADAPT_FRACTION = 0.5


def split_person(person: Person, fraction: float = ADAPT_FRACTION) -> tuple[Person, Person]:
    """(earlier decisions used to infer ω, later decisions that are scored)."""
    cut = min(person.decisions - 1, max(1, math.ceil(fraction * person.decisions)))
    return person.subset(slice(0, cut)), person.subset(slice(cut, None))


def predict_ir(
    policy: Policy, dataset: Dataset, person: Person, embedding: np.ndarray
) -> np.ndarray:
    """(T,) the decisions the exported IR policy makes (reference evaluator)."""
    rows = with_embedding(decision_rows(dataset, person), embedding)
    actions = np.asarray(evaluate(policy, rows.reshape(-1, rows.shape[-1])))
    one_hot = np.eye(len(policy.actions or ()))[actions]
    return decide(dataset, one_hot.reshape(*rows.shape[:2], -1))


def infer_embeddings(trained: TrainedPNT, dataset: Dataset) -> list[dict[str, Any]]:
    """For each held-out person: the inferred ω and the online accuracy on the inference
    set."""
    start = trained.mean_embedding().double().numpy()
    out = []
    for person in dataset.test:
        earlier, _ = split_person(person)
        omega, correct = adapt_online(
            trained.model, dataset, earlier, start, trained.config.online_lr
        )
        out.append({"embedding": omega, "online_correct": correct})
    return out


def evaluate_heldout(
    trained: TrainedPNT, dataset: Dataset, policy: Policy | None = None
) -> dict[str, Any]:
    """Accuracies on the held-out demonstrators' later decisions (see module docstring)."""
    crisp = trained.model.discretized()
    inferred = infer_embeddings(trained, dataset)
    hits = {"accuracy": 0, "accuracy_discretized": 0, "accuracy_ir": 0}
    scored = online_hits = online_total = 0
    for person, info in zip(dataset.test, inferred, strict=True):
        _, later = split_person(person)
        omega = info["embedding"]
        hits["accuracy"] += int(
            (predict(trained.model, dataset, later, omega) == later.actions).sum()
        )
        hits["accuracy_discretized"] += int(
            (predict(crisp, dataset, later, omega) == later.actions).sum()
        )
        if policy is not None:
            hits["accuracy_ir"] += int(
                (predict_ir(policy, dataset, later, omega) == later.actions).sum()
            )
        scored += later.decisions
        online_hits += int(info["online_correct"].sum())
        online_total += len(info["online_correct"])
    result: dict[str, Any] = {
        k: v / scored for k, v in hits.items() if policy is not None or k != "accuracy_ir"
    }
    result["accuracy_online"] = online_hits / max(online_total, 1)
    result["scored_decisions"] = scored
    result["embeddings"] = [info["embedding"].tolist() for info in inferred]
    return result
