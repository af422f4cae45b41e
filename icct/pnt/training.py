"""Offline PNT training (Algorithm 3, chapters 6.2.2, 6.2.4 and 6.5).

Every training demonstrator p has an embedding ω_p (a learned parameter, initialised with
uniform random values in [0, 1] and kept in [0, 1] by projection after every step). A batch
of (person, decision) rows is fed to the tree as ``[features, ω_p]``; the loss is the
cross-entropy of the demonstrated class plus ``mi_weight`` times the posterior's squared
error (the mutual-information term, eq. 6.2-6.3), which reaches θ through the predicted PMF,
ω through its target and ζ through q. The posterior is switched on only after
``pretrain_epochs`` epochs of the policy alone (chapter 6.5). θ, ω and ζ have their own
learning rates (Adam). ``embedding_dim = 0`` trains the DDT baseline: no ω, no posterior.

Departure from chapter 6.2.2 (``anneal_fraction > 0``): for the first ``anneal_fraction`` of
the epochs every node's feature selector is soft, ``softmax(ψ_i / τ)`` with τ decaying
geometrically from ``tau_start`` to ``tau_end`` over them; the remaining epochs train the
chapter's hard straight-through selector, which is also what is evaluated and discretized.
On scheduling the hard selector from the start left most nodes on their random initial
feature (held-out 76.2/71.1% on seeds 0/1, annealed 86.5/87.3%).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, TextIO

import numpy as np
import torch

from ..progress import Progress
from .datasets.base import Dataset
from .model import PNT
from .posterior import Posterior, mutual_information_loss
from .samples import classes, training_rows


@dataclass(frozen=True)
class PNTConfig:
    """Model size and training budget."""

    depth: int = 4
    embedding_dim: int = 2
    epochs: int = 60
    pretrain_epochs: int = 20
    batch_size: int = 32
    lr_theta: float = 1e-2
    lr_omega: float = 1e-1
    lr_zeta: float = 1e-2
    mi_weight: float = 0.1
    alpha: float = 1.0
    online_lr: float = 0.5
    anneal_fraction: float = 0.0
    tau_start: float = 1.0
    tau_end: float = 0.05
    restarts: int = 1
    seed: int = 0

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class TrainedPNT:
    """A trained PNT: the tree, the posterior (None without embeddings) and the training
    demonstrators' embeddings (P, d)."""

    model: PNT
    posterior: Posterior | None
    embeddings: torch.Tensor
    config: PNTConfig
    restart: int = 0  # which of config.restarts initialisations this is
    loss_history: list[float] = field(default_factory=list)  # mean training loss per epoch

    def mean_embedding(self) -> torch.Tensor:
        """Ω̄, the start of a new person's embedding (Algorithm 4)."""
        if self.embeddings.shape[0] == 0:
            return self.embeddings.new_zeros(self.model.embedding_dim)
        return self.embeddings.mean(dim=0)


def _stack_rows(dataset: Dataset) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    xs, ys, ps = [], [], []
    for p, person in enumerate(dataset.train):
        x, y, _ = training_rows(dataset, person)
        xs.append(x)
        ys.append(y)
        ps.append(np.full(len(y), p))
    return (
        torch.tensor(np.concatenate(xs), dtype=torch.float32),
        torch.tensor(np.concatenate(ys)),
        torch.tensor(np.concatenate(ps)),
    )


def log_likelihood(pmf: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Mean log-probability of ``labels`` under the PMF (clamped away from log 0)."""
    return torch.log(pmf.gather(1, labels[:, None]).clamp_min(1e-8)).mean()


def selector_tau(config: PNTConfig, epoch: int) -> float | None:
    """The soft selector's temperature in ``epoch``, None once the selector is hard."""
    soft = int(config.anneal_fraction * config.epochs)
    if epoch >= soft:
        return None
    return config.tau_start * (config.tau_end / config.tau_start) ** (epoch / max(soft - 1, 1))


def restart_seed(seed: int, restart: int) -> int:
    """The torch seed of restart ``restart`` of a run with ``seed`` (restart 0: ``seed``)."""
    if restart == 0:
        return seed
    return int(np.random.SeedSequence([seed, restart]).generate_state(1)[0])


def training_fit(trained: TrainedPNT, dataset: Dataset) -> tuple[float, float]:
    """(accuracy of the discretized tree, mean log-likelihood of the PNT) on the training
    demonstrators' own decisions with their learned embeddings: how a restart is scored
    (nothing of the held-out demonstrators is used)."""
    x, y, person = _stack_rows(dataset)
    if len(y) == 0:
        return 0.0, 0.0
    rows = torch.cat([x, trained.embeddings[person]], dim=1)
    with torch.no_grad():
        crisp = trained.model.discretized()(rows).argmax(dim=1)
        return (float((crisp == y).double().mean()), float(log_likelihood(trained.model(rows), y)))


def train_pnt(
    dataset: Dataset, config: PNTConfig, stream: TextIO | None = None, label: str = "pnt"
) -> TrainedPNT:
    """Train a PNT on ``dataset.train`` (deterministic for a given ``config.seed``); a
    progress bar called ``label`` goes to ``stream``.

    With ``config.restarts`` > 1 the whole training is repeated from that many
    initialisations (restart r has torch seed ``restart_seed(seed, r)``) and the restart
    with the best ``training_fit`` (discretized training accuracy, then log-likelihood) is
    returned: a bad initialisation (the embedding not separating the demonstrators' types)
    shows on the training data already.
    """
    if config.restarts < 1:
        raise ValueError(f"restarts must be at least 1, got {config.restarts}")
    best: tuple[tuple[float, float], TrainedPNT] | None = None
    for restart in range(config.restarts):
        suffix = f" {restart + 1}/{config.restarts}" if config.restarts > 1 else ""
        trained = _train_once(
            dataset, config, restart_seed(config.seed, restart), stream, label + suffix
        )
        trained.restart = restart
        fit = training_fit(trained, dataset)
        if best is None or fit > best[0]:
            best = (fit, trained)
    assert best is not None
    return best[1]


def _train_once(
    dataset: Dataset, config: PNTConfig, seed: int, stream: TextIO | None, label: str
) -> TrainedPNT:
    torch.manual_seed(seed)
    generator = torch.Generator().manual_seed(seed)
    x, y, person = _stack_rows(dataset)
    n_features, n_classes, d = x.shape[1], len(classes(dataset)), config.embedding_dim
    model = PNT(n_features, n_classes, d, config.depth, config.alpha)
    embeddings = torch.nn.Parameter(torch.rand(len(dataset.train), d, generator=generator))
    posterior = Posterior(n_features, n_classes, d) if d > 0 else None
    groups: list[dict[str, Any]] = [{"params": model.parameters(), "lr": config.lr_theta}]
    if posterior is not None:
        groups += [
            {"params": [embeddings], "lr": config.lr_omega},
            {"params": posterior.parameters(), "lr": config.lr_zeta},
        ]
    optimizer = torch.optim.Adam(groups)
    bar = Progress(f"{label} {dataset.name}", config.epochs, stream, unit="epochs")
    history: list[float] = []
    for epoch in range(config.epochs):
        model.selector_tau = selector_tau(config, epoch)
        order = torch.randperm(len(y), generator=generator)
        total = 0.0
        for start in range(0, len(y), config.batch_size):
            rows = order[start : start + config.batch_size]
            omega = embeddings[person[rows]]
            pmf = model(torch.cat([x[rows], omega], dim=1))
            loss = -log_likelihood(pmf, y[rows])
            if posterior is not None and epoch >= config.pretrain_epochs:
                loss = loss + config.mi_weight * mutual_information_loss(
                    posterior, x[rows], pmf, omega
                )
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            with torch.no_grad():
                embeddings.clamp_(0.0, 1.0)
            total += float(loss.detach()) * len(rows)
        history.append(total / len(y))
        bar.advance(f"loss {history[-1]:.4f}")
    model.selector_tau = None
    model.eval()
    return TrainedPNT(model, posterior, embeddings.detach().clone(), config, loss_history=history)
