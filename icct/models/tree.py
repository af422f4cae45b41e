"""ICCT and IDCT as torch modules (chapters 7.3 and 9.4 of the dissertation).

A complete tree of ``leaves`` leaves (a power of two) in heap order: decision node i has
children 2i+1 (left) and 2i+2 (right), leaves are numbered left to right. Node i computes
``comp_i = alpha_i * (w_i . x - c_i)``.

- ``mode="crisp"`` (ICCT/IDCT): node crispification keeps only the feature
  ``k = argmax_j |w_ij|`` (straight-through one-hot) and outcome crispification goes left iff
  ``comp_i >= 0`` (``diff_argmax([comp_i, 0])``: a tie picks index 0, left). The forward
  value is the crisp tree; gradients reach every parameter through the softmaxes.
- ``mode="soft"`` (the CDDT baselines): every node is ``sigmoid(comp_i)`` over all
  features and the output mixes all leaves. ``crispified()`` is the prior-work post-hoc
  conversion (chapter 7.2.1): the same parameters read as a crisp tree.

Leaves of an ICCT: static (``features=0``), e-feature sparse linear (eq. 7.6-7.7, top-e of
``|selector|`` by straight-through, no feature twice; the output is the sum over the
selected features of ``beta_j x_j + phi_j``), or complete (``features=None``), optionally
with an L1 penalty weighted by the batch-mean routing probability. IDCT leaves hold action
logits.
"""

from __future__ import annotations

import copy
from typing import Literal

import torch
from torch import Tensor, nn

from .argmax import diff_argmax, top_e

Mode = Literal["crisp", "soft"]
MODES = ("crisp", "soft")
CREDITS = ("chosen", "all")


def leaf_weights(left: Tensor, depth: int) -> Tensor:
    """(B, 2**depth) leaf weights of a complete heap-ordered tree from (B, nodes) probabilities
    of going left: each leaf's weight is the product along its path."""
    weight = left.new_ones((left.shape[0], 1))
    for level in range(depth):
        first = 2**level - 1
        p = left[:, first : first + 2**level]
        weight = torch.stack([weight * p, weight * (1 - p)], dim=2).reshape(left.shape[0], -1)
    return weight


def check_leaves(leaves: int) -> int:
    """The depth of a complete tree with ``leaves`` leaves; ValueError unless a power of two."""
    if (
        isinstance(leaves, bool)
        or not isinstance(leaves, int)
        or leaves < 1
        or leaves & (leaves - 1)
    ):
        raise ValueError(
            f"the number of leaves must be a power of two (1, 2, 4, 8, ...), got {leaves!r}"
        )
    return leaves.bit_length() - 1


class _Tree(nn.Module):
    """Decision nodes and routing shared by ICCT and IDCT."""

    def __init__(
        self,
        n_inputs: int,
        leaves: int,
        mode: Mode,
        gumbel: bool,
        tau: float,
        dtype: torch.dtype,
        alpha: float = 1.0,
    ) -> None:
        super().__init__()
        self.depth = check_leaves(leaves)
        if n_inputs < 1:
            raise ValueError(f"a tree needs at least one input, got {n_inputs}")
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        if tau <= 0:
            raise ValueError(f"tau must be positive, got {tau}")
        if not alpha > 0:
            raise ValueError(f"the initial steepness alpha must be positive, got {alpha}")
        self.n_inputs, self.leaves, self.mode, self.gumbel, self.tau = (
            n_inputs,
            leaves,
            mode,
            gumbel,
            tau,
        )
        n_nodes = leaves - 1
        self.node_weight = nn.Parameter(torch.rand(n_nodes, n_inputs, dtype=dtype))
        self.comparator = nn.Parameter(torch.randn(n_nodes, dtype=dtype))
        self.alpha = nn.Parameter(torch.full((n_nodes,), float(alpha), dtype=dtype))

    @property
    def n_nodes(self) -> int:
        return self.leaves - 1

    def _noisy(self) -> bool:
        return self.gumbel and self.training

    def go_left(self, x: Tensor) -> Tensor:
        """(B, nodes): 1 where the input goes left (crisp, exactly 0 or 1 in the forward
        value) or the probability of going left (soft)."""
        if self.mode == "soft":
            return torch.sigmoid(self.alpha * (x @ self.node_weight.T - self.comparator))
        if not self._noisy() and not (torch.is_grad_enabled() and self.node_weight.requires_grad):
            # The same decisions without the straight-through machinery: feature k of
            # largest |w| (lowest index on ties), left iff not alpha·(w_k·x_k − c) < 0.
            k = self.node_weight.abs().argmax(dim=1)
            w = self.node_weight.gather(1, k[:, None])[:, 0]
            comp = self.alpha * (x[:, k] * w - self.comparator)
            return (~(comp < 0)).to(x.dtype)
        one_hot = diff_argmax(self.node_weight.abs(), self.tau, self._noisy())
        comp = self.alpha * (x @ (one_hot * self.node_weight).T - self.comparator)
        if self._noisy():
            outcome = diff_argmax(
                torch.stack([comp, torch.zeros_like(comp)], dim=-1), self.tau, True
            )
            return outcome[..., 0]
        # diff_argmax([comp, 0])[..., 0] without building the pair: the hard value is
        # "not comp < 0" (argmax's first index on ties and NaN), the soft one sigmoid(comp/tau).
        soft = torch.sigmoid(comp / self.tau)
        return (~(comp < 0)).to(comp.dtype) + (soft - soft.detach())

    def route(self, x: Tensor) -> Tensor:
        """(B, leaves): the weight of each leaf (one-hot when crisp)."""
        return leaf_weights(self.go_left(x), self.depth)

    def leaf_index(self, x: Tensor) -> Tensor:
        """(B,) heap node id of the leaf each input reaches in the crisp tree (the post-hoc
        crisp tree of a soft model), as the IR export numbers nodes."""
        with torch.no_grad():
            crisp = self if self.mode == "crisp" and not self._noisy() else self.crispified()
            crisp.eval()
            return crisp.route(x).argmax(dim=1) + self.n_nodes

    def crispified(self) -> _Tree:
        """A copy read as a crisp tree: the prior-work post-hoc crispification of a soft
        tree (argmax feature per node, infinitely steep nodes), or a copy of a crisp one."""
        crisp = copy.deepcopy(self)
        crisp.mode = "crisp"
        return crisp


class ICCT(_Tree):
    """Interpretable continuous control tree: the mean action of a tree policy.

    ``features``: 0 for static leaves, e for e-feature sparse linear leaves, None for
    complete linear leaves; ``l1`` > 0 (complete leaves only) adds the L1-sparse penalty.
    ``credit`` (sparse leaves): "chosen" trains only the coefficients of the features a leaf
    uses (the straight-through selection of eq. 7.6: the others keep their initial values);
    "all" also gives every other feature's coefficient the gradient of its softmax share.
    The forward value is the same.
    """

    def __init__(
        self,
        n_inputs: int,
        n_outputs: int,
        leaves: int,
        features: int | None = 2,
        *,
        mode: Mode = "crisp",
        l1: float = 0.0,
        gumbel: bool = False,
        tau: float = 1.0,
        alpha: float = 1.0,
        credit: str = "chosen",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__(n_inputs, leaves, mode, gumbel, tau, dtype, alpha)
        if credit not in CREDITS:
            raise ValueError(f"credit must be one of {', '.join(CREDITS)}, got {credit!r}")
        self.credit = credit
        if features is not None and not 0 <= features <= n_inputs:
            raise ValueError(
                f"features must be between 0 and the number of inputs "
                f"({n_inputs}) or None (complete leaves), got {features}"
            )
        if l1 < 0 or (l1 > 0 and features is not None):
            raise ValueError("l1 must be >= 0 and needs complete leaves (features=None)")
        if n_outputs < 1:
            raise ValueError(f"an ICCT needs at least one output, got {n_outputs}")
        self.n_outputs, self.features, self.l1 = n_outputs, features, l1
        shape = (leaves, n_outputs)
        if features == 0:
            self.leaf_value = nn.Parameter(0.1 * torch.randn(*shape, dtype=dtype))
        elif features is None:
            self.leaf_weight = nn.Parameter(0.1 * torch.randn(*shape, n_inputs, dtype=dtype))
            self.leaf_bias = nn.Parameter(0.1 * torch.randn(*shape, dtype=dtype))
        else:
            self.leaf_selector = nn.Parameter(torch.rand(*shape, n_inputs, dtype=dtype))
            self.leaf_weight = nn.Parameter(0.1 * torch.randn(*shape, n_inputs, dtype=dtype))
            self.leaf_bias = nn.Parameter(0.1 * torch.randn(*shape, n_inputs, dtype=dtype))
        self._route_mean: Tensor | None = None

    @property
    def leaf_kind(self) -> str:
        """static, sparse or complete."""
        if self.features == 0:
            return "static"
        return "complete" if self.features is None else "sparse"

    @property
    def variant(self) -> str:
        """The name chapter 7.7.1 uses for this configuration."""
        if self.mode == "soft":
            return {"static": "cddt", "complete": "cddt-controllers"}.get(
                self.leaf_kind, f"cddt-{self.features}-feature"
            )
        if self.l1 > 0:
            return "icct-l1-sparse"
        return {"static": "icct-static", "complete": "icct-complete"}.get(
            self.leaf_kind, f"icct-{self.features}-feature"
        )

    def selection(self) -> tuple[Tensor, Tensor]:
        """Sparse leaves: the straight-through e-hot selection (L, out, m) and the picked
        features in picking order (L, out, e)."""
        return top_e(self.leaf_selector.abs(), self.features or 0, self.tau, self._noisy())

    def leaf_values(self, x: Tensor) -> Tensor:
        """(B, leaves, outputs): every leaf's controller output."""
        if self.leaf_kind == "static":
            return self.leaf_value.expand(x.shape[0], -1, -1)
        # Linear leaves add their terms in the export's order, ((b + w_0·x_0) + w_1·x_1)
        # + ..., so a float64 copy computes the IR's leaf values bit for bit.
        if self.leaf_kind == "complete":
            value = self.leaf_bias.expand(x.shape[0], -1, -1)
            for j in range(self.n_inputs):
                value = value + self.leaf_weight[..., j] * x[:, None, None, j]
            return value
        # Sparse leaves: the bias is the sum of the picked biases in picking order, the
        # terms follow in that order; the straight-through term adds an exact zero and
        # carries the selector's gradient.
        chosen, picked = self.selection()
        bias = self.leaf_bias.gather(-1, picked)
        weight = self.leaf_weight.gather(-1, picked)
        value = x.new_zeros((x.shape[0], *bias.shape[:-1]))
        for r in range(picked.shape[-1]):
            value = value + bias[..., r]
        for r in range(picked.shape[-1]):
            value = value + weight[..., r] * x[:, picked[..., r]]
        if not torch.is_grad_enabled():
            return value
        terms = self.leaf_weight * x[:, None, None, :] + self.leaf_bias
        value = value + ((chosen - chosen.detach()) * terms).sum(dim=-1)
        if self.credit == "all":
            # Coefficients of features a leaf does not use get the gradient their softmax
            # share would earn them, so the selector compares trained alternatives, not
            # their random initial values (the forward value gains an exact zero).
            with torch.no_grad():
                hard = chosen.detach()
                share = (1.0 - hard) * torch.softmax(self.leaf_selector.abs() / self.tau, -1)
            value = value + (share * (terms - terms.detach())).sum(dim=-1)
        return value

    def forward_leaves(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """(leaf weights (B, leaves), mean output (B, outputs))."""
        weight = self.route(x)
        if self.training and self.l1 > 0:
            self._route_mean = weight.detach().mean(dim=0)
        return weight, torch.einsum("bl,blo->bo", weight, self.leaf_values(x))

    def forward(self, x: Tensor) -> Tensor:
        return self.forward_leaves(x)[1]

    def l1_penalty(self) -> Tensor:
        """``l1 * sum_l mean_routing_l * |W_l|_1`` with the routing of the last training
        forward (zero before any, or when l1 is 0)."""
        if self.l1 == 0 or self._route_mean is None:
            return self.comparator.new_zeros(())
        per_leaf = self.leaf_weight.abs().sum(dim=(1, 2))
        return self.l1 * (self._route_mean * per_leaf).sum()


class IDCT(_Tree):
    """Interpretable discrete control tree: a distribution over ``n_actions`` actions."""

    def __init__(
        self,
        n_inputs: int,
        n_actions: int,
        leaves: int,
        *,
        mode: Mode = "crisp",
        gumbel: bool = False,
        tau: float = 1.0,
        alpha: float = 1.0,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__(n_inputs, leaves, mode, gumbel, tau, dtype, alpha)
        if n_actions < 1:
            raise ValueError(f"an IDCT needs at least one action, got {n_actions}")
        self.n_actions = n_actions
        self.leaf_logits = nn.Parameter(0.1 * torch.randn(leaves, n_actions, dtype=dtype))

    @property
    def variant(self) -> str:
        return "cddt-discrete" if self.mode == "soft" else "idct"

    def logits(self, x: Tensor) -> Tensor:
        """(B, actions) log-probabilities: the reached leaf's (crisp) or the log of the
        mixture (soft)."""
        weight = self.route(x)
        if self.mode == "crisp":
            return weight @ torch.log_softmax(self.leaf_logits, dim=-1)
        mixture = weight @ torch.softmax(self.leaf_logits, dim=-1)
        return torch.log(mixture.clamp_min(torch.finfo(mixture.dtype).tiny))

    def forward(self, x: Tensor) -> Tensor:
        """(B, actions) action probabilities."""
        return torch.softmax(self.logits(x), dim=-1)
