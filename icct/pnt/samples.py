"""From demonstrations to model inputs, and from model outputs back to decisions.

Pointwise datasets feed the state (the decision's context) to the tree, one row per decision,
and the tree's classes are the actions. Pairwise datasets (eq. 6.4-6.6) feed
``[x̄, x_a − x_a']`` (the context, then the difference of two actions' feature rows); the
tree's two classes are "a' preferred" (0) and "a preferred" (1). Training uses both orders
of every pair (chosen action, other action); a decision is made by scoring every action a
with ``Σ_{a'≠a} f(a, a')`` and taking the argmax (lowest index on ties). The person
embedding is appended after these features.
"""

from __future__ import annotations

import numpy as np

from .datasets.base import Bounds, Dataset, Person

PAIRWISE_CLASSES = ("prefer_other", "prefer_this")


def feature_names(dataset: Dataset) -> list[str]:
    """Names of the tree's state features (before the embedding)."""
    return [*dataset.context_names, *(f"d_{n}" for n in dataset.option_names)]


def _difference_bounds(b: Bounds) -> Bounds:
    low, high = b
    if low is None or high is None:
        return (None, None)
    return (low - high, high - low)


def feature_bounds(dataset: Dataset) -> list[Bounds]:
    """Declared domain of each state feature (a difference of two option features spans
    ``[low − high, high − low]``)."""
    return [*dataset.context_bounds, *(_difference_bounds(b) for b in dataset.option_bounds)]


def classes(dataset: Dataset) -> tuple[str, ...]:
    """The tree's output classes: the actions, or the two pairwise preferences."""
    return PAIRWISE_CLASSES if dataset.pairwise else dataset.action_names


def _pairs(dataset: Dataset) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.nonzero(~np.eye(dataset.n_actions, dtype=bool))
    return a, b


def decision_rows(dataset: Dataset, person: Person) -> np.ndarray:
    """(T, R, n): the rows a decision is made from; R = 1 for pointwise datasets and
    R = A·(A−1) ordered pairs (a, a') in row-major order for pairwise ones."""
    if person.options is None:
        return person.context[:, None, :]
    a, b = _pairs(dataset)
    diff = person.options[:, a, :] - person.options[:, b, :]
    context = np.broadcast_to(
        person.context[:, None, :], (*diff.shape[:2], person.context.shape[1])
    )
    return np.concatenate([context, diff], axis=2)


def training_rows(dataset: Dataset, person: Person) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows, class labels and the decision each row belongs to: the decision itself for a
    pointwise dataset; for a pairwise one, for every other action a' the pair
    (chosen, a') labelled 1 and (a', chosen) labelled 0 (eq. 6.4-6.5)."""
    t = np.arange(person.decisions)
    if person.options is None:
        return person.context, person.actions.astype(np.int64), t
    rows = decision_rows(dataset, person)
    a, b = _pairs(dataset)
    chosen = person.actions[:, None]
    positive = a[None, :] == chosen
    negative = b[None, :] == chosen
    keep = positive | negative
    tt, rr = np.nonzero(keep)
    return rows[tt, rr], positive[tt, rr].astype(np.int64), tt


def decide(dataset: Dataset, probs: np.ndarray) -> np.ndarray:
    """(T,) actions from the class probabilities (T, R, C) of ``decision_rows``."""
    if not dataset.pairwise:
        return probs[:, 0, :].argmax(axis=1)
    n = dataset.n_actions
    a, _ = _pairs(dataset)
    scores = np.zeros((probs.shape[0], n))
    np.add.at(scores.T, a, probs[:, :, 1].T)  # scores[:, a[r]] += probs[:, r, 1], r in order
    return scores.argmax(axis=1)
