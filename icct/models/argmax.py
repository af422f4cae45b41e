"""Straight-through argmax and top-e selection (Algorithm 8, eq. 7.6 of the dissertation).

The forward value is the exact hard one-hot (``hard + (soft - soft.detach())`` adds an exact
zero), so a crisp forward really routes like a decision tree; the gradient is the softmax's.
"""

from __future__ import annotations

import torch
from torch import Tensor


def gumbel_noise(like: Tensor) -> Tensor:
    """Standard Gumbel noise shaped like ``like`` (for the Gumbel-softmax ablation)."""
    u = torch.rand_like(like).clamp_(1e-10, 1.0 - 1e-7)
    return -torch.log(-torch.log(u))


def diff_argmax(q: Tensor, tau: float = 1.0, gumbel: bool = False) -> Tensor:
    """One-hot of the argmax of ``q`` along the last axis (lowest index on ties), with the
    gradient of ``softmax(q / tau)``; ``gumbel`` perturbs the logits first.

    The argmax is taken of the logits, not of the softmax: rounding can make the softmax
    of distinct logits equal (``softmax([-1e-17, 0])`` is ``[0.5, 0.5]``), which would move
    a crisp node's decision away from the exact sign of its comparison.
    """
    logits = q + gumbel_noise(q) if gumbel else q
    hard = torch.nn.functional.one_hot(logits.argmax(dim=-1), q.shape[-1]).to(q.dtype)
    if not (torch.is_grad_enabled() and q.requires_grad):  # the same value, no gradient
        return hard
    soft = torch.softmax(logits / tau, dim=-1)
    return hard + (soft - soft.detach())


def top_e(q: Tensor, e: int, tau: float = 1.0, gumbel: bool = False) -> tuple[Tensor, Tensor]:
    """An e-hot selection of the largest entries of ``q`` (last axis) by ``e`` rounds of
    ``diff_argmax``, each round masking what was picked so that no entry is picked twice.

    Returns the straight-through e-hot vector and the picked indices in picking order.
    Without a gradient to carry (and without noise) the picks are read off a stable
    descending sort, which orders ties by index as the repeated argmax does.
    """
    if not gumbel and not (torch.is_grad_enabled() and q.requires_grad):
        indices = torch.sort(q, dim=-1, descending=True, stable=True).indices[..., :e]
        return torch.zeros_like(q).scatter_(-1, indices, 1.0), indices
    picked_mask = torch.zeros_like(q, dtype=torch.bool)
    selection = torch.zeros_like(q)
    order = []
    for _ in range(e):
        masked = q.masked_fill(picked_mask, float("-inf"))
        h = diff_argmax(masked, tau, gumbel)
        index = h.detach().argmax(dim=-1)
        order.append(index)
        picked_mask = picked_mask | torch.nn.functional.one_hot(index, q.shape[-1]).bool()
        selection = selection + h
    indices = torch.stack(order, dim=-1) if order else q.new_zeros((*q.shape[:-1], 0)).long()
    return selection, indices
