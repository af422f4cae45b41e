"""Baselines in the PNT harness (Table 6.1), scored on the same held-out decisions.

- ``cart``: one homogeneous decision tree (scikit-learn CART, depth 10 as chapter 6.5).
- ``mlp``: one homogeneous MLP.
- ``kmeans_mlp``: the two-step method of [61]: demonstrators are clustered by k-means on a
  behaviour descriptor (the mean over their decisions of ``state ⊗ one_hot(action)``, or of
  the chosen action's features for a pairwise dataset), one MLP is trained per cluster; a
  held-out person joins the cluster nearest to the descriptor of their earlier decisions.
- ``ddt``: the same tree and training as the PNT without embeddings (``embedding_dim = 0``).

The homogeneous models see the whole decision state flattened (``Dataset.flat_states``) and
are trained on the training demonstrators only.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from typing import Any, Protocol, TextIO

import numpy as np
from sklearn.cluster import KMeans
from sklearn.exceptions import ConvergenceWarning
from sklearn.neural_network import MLPClassifier
from sklearn.tree import DecisionTreeClassifier

from .adaptation import predict
from .datasets.base import Dataset, Person
from .evaluation import split_person
from .training import PNTConfig, train_pnt

CLUSTERS = {"lowdim": 2}
DEFAULT_CLUSTERS = 3


class _Classifier(Protocol):
    def predict(self, x: np.ndarray) -> np.ndarray: ...


class _Constant:
    """The only action a cluster ever took."""

    def __init__(self, action: int) -> None:
        self.action = action

    def predict(self, x: np.ndarray) -> np.ndarray:
        return np.full(len(x), self.action)


def _stack(
    dataset: Dataset, people: tuple[Person, ...] | list[Person]
) -> tuple[np.ndarray, np.ndarray]:
    return (
        np.concatenate([dataset.flat_states(p) for p in people]),
        np.concatenate([p.actions for p in people]),
    )


def _mlp(x: np.ndarray, y: np.ndarray, seed: int) -> _Classifier:
    if len(np.unique(y)) == 1:
        return _Constant(int(y[0]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return MLPClassifier((64, 32), max_iter=300, random_state=seed).fit(x, y)


def descriptor(dataset: Dataset, person: Person) -> np.ndarray:
    """A person's behaviour summary for clustering (see module docstring)."""
    if person.options is not None:
        return person.options[np.arange(person.decisions), person.actions].mean(axis=0)
    one_hot = np.eye(dataset.n_actions)[person.actions]
    states = dataset.flat_states(person)
    return (states[:, :, None] * one_hot[:, None, :]).reshape(person.decisions, -1).mean(0)


def _accuracy(predictions: list[np.ndarray], people: list[Person]) -> float:
    hits = sum(int((p == q.actions).sum()) for p, q in zip(predictions, people, strict=True))
    return hits / sum(q.decisions for q in people)


def baseline_accuracies(
    dataset: Dataset, config: PNTConfig, stream: TextIO | None = None
) -> dict[str, float]:
    """Accuracy of every baseline on the held-out demonstrators' later decisions."""
    seed = config.seed
    x, y = _stack(dataset, dataset.train)
    halves = [split_person(p) for p in dataset.test]
    later = [b for _, b in halves]
    out: dict[str, Any] = {}
    for name, model in (
        ("cart", DecisionTreeClassifier(max_depth=10, random_state=seed).fit(x, y)),
        ("mlp", _mlp(x, y, seed)),
    ):
        out[name] = _accuracy([model.predict(dataset.flat_states(p)) for p in later], later)
    k = min(CLUSTERS.get(dataset.name, DEFAULT_CLUSTERS), len(dataset.train))
    kmeans = KMeans(k, n_init=10, random_state=seed).fit(
        np.stack([descriptor(dataset, p) for p in dataset.train])
    )
    members: dict[int, list[Person]] = {}
    for label, person in zip(kmeans.labels_, dataset.train, strict=True):
        members.setdefault(int(label), []).append(person)
    experts = {c: _mlp(*_stack(dataset, people), seed) for c, people in members.items()}
    clusters = kmeans.predict(np.stack([descriptor(dataset, a) for a, _ in halves]))
    out["kmeans_mlp"] = _accuracy(
        [
            experts[int(c)].predict(dataset.flat_states(p))
            for c, p in zip(clusters, later, strict=True)
        ],
        later,
    )
    ddt = train_pnt(dataset, replace(config, embedding_dim=0), stream, label="ddt")
    out["ddt"] = _accuracy([predict(ddt.model, dataset, p, np.zeros(0)) for p in later], later)
    return out
