"""PPO with an IDCT policy for discrete actions (the value function stays an MLP).

``IDCTPolicy`` keeps SB3's actor-critic machinery with an empty policy MLP (the latent is
the observation itself) and replaces the action head by an IDCT, whose log-probabilities
are the Categorical distribution's logits: the deterministic action is the reached leaf's
argmax, as in the IR.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import Schedule
from torch import Tensor, nn

from ..models import IDCT
from .errors import TrainError


class TreeLogits(nn.Module):
    """The action head: observation → IDCT log-probabilities."""

    def __init__(self, tree: IDCT) -> None:
        super().__init__()
        self.tree = tree

    def forward(self, latent: Tensor) -> Tensor:
        return self.tree.logits(latent)


class IDCTPolicy(ActorCriticPolicy):
    """ActorCriticPolicy whose actor is an IDCT; ``tree_kwargs`` go to ``IDCT``."""

    def __init__(
        self, *args: Any, tree_kwargs: dict[str, Any] | None = None, **kwargs: Any
    ) -> None:
        self.tree_kwargs = dict(tree_kwargs or {"leaves": 8})
        kwargs.setdefault("net_arch", {"pi": [], "vf": [64, 64]})
        super().__init__(*args, **kwargs)

    def _build(self, lr_schedule: Schedule) -> None:
        if not isinstance(self.action_space, gym.spaces.Discrete):
            raise TrainError(f"an IDCT needs a Discrete action space, got {self.action_space}")
        super()._build(lr_schedule)
        tree = IDCT(self.mlp_extractor.latent_dim_pi, int(self.action_space.n), **self.tree_kwargs)
        self.action_net = TreeLogits(tree)
        self.optimizer = self.optimizer_class(  # type: ignore[call-arg]  # SB3 types it as Optimizer, no lr
            self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "tree_kwargs": self.tree_kwargs}


def make_ppo(
    env: gym.Env,
    *,
    leaves: int,
    seed: int | None = None,
    tree_kwargs: dict[str, Any] | None = None,
    **ppo_kwargs: Any,
) -> PPO:
    """An SB3 PPO agent with an IDCT of ``leaves`` leaves."""
    if not isinstance(env.action_space, gym.spaces.Discrete):
        raise TrainError(f"PPO with an IDCT needs a Discrete action space, got {env.action_space}")
    policy_kwargs = {
        "tree_kwargs": {"leaves": leaves, **(tree_kwargs or {})},
        **ppo_kwargs.pop("policy_kwargs", {}),
    }
    return PPO(
        IDCTPolicy,
        env,
        seed=seed,
        policy_kwargs=policy_kwargs,
        verbose=0,
        device="cpu",
        **ppo_kwargs,
    )
