"""Inferring a new person's embedding online (Algorithm 4) and predicting their decisions.

θ stays fixed. The embedding starts at the mean of the training embeddings; for each
observed decision in time order the model first predicts it with the current ω (that
prediction is scored as "online" accuracy), then takes one SGD step of size ``lr`` on the
cross-entropy of the observed decision (all its pairwise rows for a pairwise dataset) with
respect to ω alone, projected back into [0, 1]. The posterior is not used at run time.
"""

from __future__ import annotations

import numpy as np
import torch

from .datasets.base import Dataset, Person
from .model import PNT
from .samples import decide, decision_rows, training_rows
from .training import log_likelihood


def with_embedding(rows: np.ndarray, embedding: np.ndarray) -> np.ndarray:
    """``rows`` (..., n) with the embedding appended to every row (float64)."""
    emb = np.broadcast_to(
        np.asarray(embedding, dtype=np.float64), (*rows.shape[:-1], len(embedding))
    )
    return np.concatenate([rows, emb], axis=-1)


def predict(model: PNT, dataset: Dataset, person: Person, embedding: np.ndarray) -> np.ndarray:
    """(T,) the actions the model chooses for ``person``'s decisions with ``embedding``."""
    rows = with_embedding(decision_rows(dataset, person), embedding)
    with torch.no_grad():
        x = torch.tensor(rows.reshape(-1, rows.shape[-1]), dtype=torch.float32)
        probs = model(x).double().numpy().reshape(*rows.shape[:2], -1)
    return decide(dataset, probs)


def adapt_online(
    model: PNT, dataset: Dataset, person: Person, start: np.ndarray, lr: float
) -> tuple[np.ndarray, np.ndarray]:
    """Algorithm 4 over ``person``'s decisions: the final embedding and, per decision,
    whether the prediction made before seeing it was right."""
    omega = torch.tensor(np.asarray(start, dtype=np.float32), requires_grad=True)
    rows, labels, decision = training_rows(dataset, person)
    x_all = torch.tensor(rows, dtype=torch.float32)
    y_all = torch.tensor(labels)
    correct = np.zeros(person.decisions, dtype=bool)
    for t in range(person.decisions):
        current = omega.detach().double().numpy()
        correct[t] = (
            predict(model, dataset, person.subset(slice(t, t + 1)), current)[0] == person.actions[t]
        )
        if omega.numel() == 0:
            continue
        mask = torch.from_numpy(decision == t)
        x = torch.cat([x_all[mask], omega.expand(int(mask.sum()), -1)], dim=1)
        loss = -log_likelihood(model(x), y_all[mask])
        (grad,) = torch.autograd.grad(loss, omega)
        with torch.no_grad():
            omega -= lr * grad
            omega.clamp_(0.0, 1.0)
    return omega.detach().double().numpy(), correct
