"""The Personalized Neural Tree as a torch module (chapter 6.2.2-6.2.3).

A complete tree of ``2**depth`` leaves in heap order (node i has children 2i+1 and 2i+2,
leaves left to right, as ``icct.models``). The input is ``x = [s, ω]``: the state features
followed by the person embedding. Decision node i gives the probability of going left
(TRUE) as ``σ(α · ψ̂_i · (β_i ∘ x − φ_i))`` where ψ̂_i is the straight-through one-hot of
``argmax ψ_i`` (the per-node feature selector), so every node already compares a single
feature in the forward pass. Leaves hold logits whose softmax is the leaf's action PMF; the
output is the routing-weighted sum of the leaf PMFs.

Departure (training only): while ``selector_tau`` is set, the selector is the soft
``softmax(ψ_i / τ)`` instead of the straight-through one-hot, so a node compares a blend of
features and every feature's ψ gets the gradient of its share of the comparison. Training
anneals τ and then returns to the hard selector (``icct.pnt.training``); with the hard
straight-through selector from the start most nodes kept their random initial feature.

``discretized()`` (chapter 6.2.3) is the same parameters read as a decision tree: α → ∞
(go left iff ``α·(β_ik·x_k − φ_ik) >= 0``, a tie goes left, through the straight-through
argmax of ``icct.models.argmax``) and each leaf's PMF replaced by the one-hot of its argmax.
"""

from __future__ import annotations

import copy

import torch
from torch import Tensor, nn

from ..models.argmax import diff_argmax
from ..models.tree import leaf_weights


class PNT(nn.Module):
    """PMF over ``n_classes`` for inputs of ``n_features`` state features + ``embedding_dim``
    embedding features, from a tree of depth ``depth``."""

    def __init__(
        self, n_features: int, n_classes: int, embedding_dim: int, depth: int, alpha: float = 1.0
    ) -> None:
        super().__init__()
        if depth < 1:
            raise ValueError(f"depth must be at least 1, got {depth}")
        if n_features + embedding_dim < 1 or n_classes < 2:
            raise ValueError("a PNT needs at least one input and two classes")
        self.n_features, self.n_classes = n_features, n_classes
        self.embedding_dim, self.depth = embedding_dim, depth
        n_in, n_nodes = n_features + embedding_dim, 2**depth - 1
        self.beta = nn.Parameter(torch.rand(n_nodes, n_in))
        self.phi = nn.Parameter(torch.rand(n_nodes, n_in))
        self.psi = nn.Parameter(torch.rand(n_nodes, n_in))
        self.alpha = nn.Parameter(torch.tensor(float(alpha)))
        self.leaf_logits = nn.Parameter(0.1 * torch.randn(2**depth, n_classes))
        self.crisp = False
        self.selector_tau: float | None = None

    @property
    def n_inputs(self) -> int:
        return self.n_features + self.embedding_dim

    @property
    def n_nodes(self) -> int:
        return 2**self.depth - 1

    @property
    def leaves(self) -> int:
        return 2**self.depth

    def selected(self) -> Tensor:
        """(nodes,) the feature index each node compares (argmax of ψ_i)."""
        return self.psi.detach().argmax(dim=1)

    def go_left(self, x: Tensor) -> Tensor:
        """(B, nodes): probability of going left, exactly 0 or 1 when discretized."""
        if self.selector_tau is not None and not self.crisp:
            select = torch.softmax(self.psi / self.selector_tau, dim=1)
        else:
            select = diff_argmax(self.psi)
        comp = self.alpha * (x @ (select * self.beta).T - (select * self.phi).sum(dim=1))
        if not self.crisp:
            return torch.sigmoid(comp)
        return diff_argmax(torch.stack([comp, torch.zeros_like(comp)], dim=-1))[..., 0]

    def route(self, x: Tensor) -> Tensor:
        """(B, leaves): the probability of reaching each leaf (one-hot when discretized)."""
        return leaf_weights(self.go_left(x), self.depth)

    def leaf_pmf(self) -> Tensor:
        """(leaves, classes): each leaf's PMF (one-hot of the argmax when discretized)."""
        if self.crisp:
            return diff_argmax(self.leaf_logits)
        return torch.softmax(self.leaf_logits, dim=1)

    def forward(self, x: Tensor) -> Tensor:
        """(B, classes): the action PMF for inputs ``x = [s, ω]`` (B, n_features + d)."""
        return self.route(x) @ self.leaf_pmf()

    def discretized(self) -> PNT:
        """A copy that is the interpretable decision tree of chapter 6.2.3."""
        crisp = copy.deepcopy(self)
        crisp.crisp = True
        return crisp
