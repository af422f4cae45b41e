"""The trained tree in float64: the like-for-like partner of the IR in every comparison.

The agent acts in float32 (SB3 casts observations to float32); the IR computes in float64.
``Float64Tree`` is a float64 copy of the agent's ICCT/IDCT module: its forward computes
each leaf value in the export's order (``icct.models.tree``), so it equals the IR's leaf
value bit for bit wherever both reach the same leaf. Routing can differ only where an input
is within rounding of a threshold: the module goes left iff ``alpha·(w·x − c) >= 0``, the
IR compares ``x`` with ``c / w``. ``near_threshold`` finds such inputs (within ``BAND``).

The deployed continuous output is SAC's ``low + 0.5·(tanh(u) + 1)·(high − low)`` in float64
with the C library's tanh, as the IR defines it: torch's vectorised float64 tanh differs from
it by one ulp on about a third of the inputs, a property of the tanh, not of the export.
A discrete output is the argmax of the reached leaf's probabilities, lowest index on ties.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm

from ..ir import Policy, Split
from ..models import IDCT
from .rollout import run_episodes
from .to_ir import tree_of

BAND = 1e-9


def near_threshold(policy: Policy, X: np.ndarray, band: float = BAND) -> np.ndarray:
    """(B,) True where some input is within ``band`` (times ``max(1, |t|)``) of the
    threshold ``t`` of a split on that input."""
    X = np.asarray(X, dtype=np.float64).reshape(-1, len(policy.inputs))
    near = np.zeros(X.shape[0], dtype=bool)
    for node in policy.nodes:
        if isinstance(node, Split):
            t = node.threshold
            near |= np.abs(X[:, node.feature] - t) <= band * max(1.0, abs(t))
    return near


class Float64Tree:
    """A float64 copy of an agent's tree with the agent's deployed output."""

    def __init__(self, agent: BaseAlgorithm) -> None:
        self.tree = copy.deepcopy(tree_of(agent)).double().eval()
        self.discrete = isinstance(self.tree, IDCT)
        space = agent.action_space
        if not self.discrete:
            assert isinstance(space, gym.spaces.Box)
            self.low = space.low.astype(np.float64)
            self.high = space.high.astype(np.float64)

    def leaf_values(self, X: np.ndarray) -> np.ndarray:
        """(B, outputs) leaf values before the transform (continuous), (B, actions)
        probabilities (discrete)."""
        x = torch.as_tensor(np.asarray(X, dtype=np.float64).reshape(-1, self.tree.n_inputs))
        with torch.no_grad():
            return self.tree(x).numpy()

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """(B, outputs) deployed outputs, or (B,) actions for a discrete tree."""
        u = self.leaf_values(X)
        if self.discrete:
            return u.argmax(axis=1)
        squashed = np.fromiter(
            map(math.tanh, u.reshape(-1).tolist()), dtype=np.float64, count=u.size
        ).reshape(u.shape)
        return self.low + 0.5 * (squashed + 1.0) * (self.high - self.low)

    def act(self, obs: Any) -> Any:
        """The action for one raw observation, typed as the IR rollout types it."""
        out = self(np.asarray(obs, dtype=np.float64).reshape(1, -1))[0]
        return int(out) if self.discrete else np.asarray(out, dtype=np.float32)


def float64_returns(
    agent: BaseAlgorithm, policy: Policy, env_id: str, episodes: int, seed: int
) -> tuple[list[float], int]:
    """Episode returns of the float64 copy on the given episode seeds, and how many of the
    observations it acted on were near a threshold of ``policy`` (where the IR may route
    differently)."""
    double = Float64Tree(agent)
    near = 0

    def act(obs: Any) -> Any:
        nonlocal near
        near += int(near_threshold(policy, np.asarray(obs))[0])
        return double.act(obs)

    return run_episodes(env_id, act, episodes, seed), near
