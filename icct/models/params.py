"""Parameter counts of tree models by the formulas of chapter 7.7.1 of the dissertation.

N_l leaves, m inputs, e features per sparse leaf, d_a outputs (actions for IDCT). A crisp
decision node counts 3 (feature, threshold, steepness), a soft one m + 2.
"""

from __future__ import annotations

from .tree import ICCT, IDCT


def active_parameters(model: ICCT | IDCT) -> int:
    """The active parameters chapter 7.7.1 counts for the model's variant."""
    n_l, m = model.leaves, model.n_inputs
    nodes = (m + 2 if model.mode == "soft" else 3) * (n_l - 1)
    if isinstance(model, IDCT):
        return nodes + model.n_actions * n_l
    d_a = model.n_outputs
    per_output = {"static": 1, "complete": m + 1}.get(
        model.leaf_kind, 2 * (model.features or 0) + 1
    )
    return nodes + per_output * d_a * n_l


def trainable_parameters(model: ICCT | IDCT) -> int:
    """Every trainable number, active or not (what MLP-Upper is sized against)."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
