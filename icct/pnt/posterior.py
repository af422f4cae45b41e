"""The approximate posterior q(ω | s, a) of chapter 6.2.2 (eq. 6.2-6.3, Theorem 6.2.1).

An MLP from the state features and the policy's predicted action PMF to the mean of a
normal distribution over ω with constant variance; with σ_p = 0 (as the dissertation sets
it) the sample is the mean, and maximizing its log-likelihood is minimizing the squared
error to the embedding that produced the action. Its output is squashed into the embedding
range [0, 1].
"""

from __future__ import annotations

import torch
from torch import Tensor, nn


class Posterior(nn.Module):
    """q(ω | s, â): ``n_features`` state features + ``n_classes`` action probabilities in,
    the mean embedding (``embedding_dim``, in [0, 1]) out."""

    def __init__(
        self, n_features: int, n_classes: int, embedding_dim: int, hidden: int = 32
    ) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(n_features + n_classes, hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Linear(hidden, embedding_dim),
        )

    def forward(self, state: Tensor, action_pmf: Tensor) -> Tensor:
        return torch.sigmoid(self.net(torch.cat([state, action_pmf], dim=1)))


def mutual_information_loss(
    posterior: Posterior, state: Tensor, action_pmf: Tensor, embedding: Tensor
) -> Tensor:
    """The negative of the lower bound L_G of eq. 6.2 up to constants: the mean squared
    error between q's sample (its mean, σ_p = 0) and the embedding used (Theorem 6.2.1).

    The embedding is the target, held fixed (detached): the bound treats H(ω) as a
    constant, and letting the loss move ω toward q's output instead collapses every
    person's ω onto one point, which makes ω useless to the tree. ω still gets this
    term's gradient through ``action_pmf``, the policy's output for that ω."""
    return ((posterior(state, action_pmf) - embedding.detach()) ** 2).sum(dim=1).mean()
