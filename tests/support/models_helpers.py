"""Shared helpers for the learner tests: random-signed models, probing inputs, threshold bands."""

from __future__ import annotations

import numpy as np
import torch

from icct.ir import Policy, Split

REL_BAND = 1e-6

# Small tensors: one thread is fastest, and the cores are shared.
torch.set_num_threads(1)


def randomize_signs(model: torch.nn.Module, seed: int) -> None:
    """Node weights and steepness of both signs, so every export direction occurs."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        model.node_weight.copy_(torch.randn(model.node_weight.shape, generator=gen))
        model.alpha.copy_(torch.randn(model.alpha.shape, generator=gen))


def probe_inputs(policy: Policy, rows: int, seed: int) -> np.ndarray:
    """Half Gaussian inputs, half with one feature set at, or one ulp beside, a threshold."""
    rng = np.random.default_rng(seed)
    n = len(policy.inputs)
    x = rng.normal(scale=1.5, size=(rows, n))
    splits = [s for s in policy.nodes if isinstance(s, Split)]
    if splits:
        for r in range(rows // 2):
            s = splits[rng.integers(len(splits))]
            step = rng.integers(-1, 2)
            t = s.threshold
            x[r, s.feature] = t if step == 0 else np.nextafter(t, step * np.inf)
    return x


def near_threshold(policy: Policy, x: np.ndarray) -> np.ndarray:
    """Rows with some feature within REL_BAND (relative) of a threshold split on it."""
    near = np.zeros(x.shape[0], dtype=bool)
    for s in policy.nodes:
        if isinstance(s, Split):
            t = s.threshold
            near |= np.abs(x[:, s.feature] - t) <= REL_BAND * max(abs(t), 1e-300)
    return near
