"""SAC with an ICCT actor (the critic stays an MLP).

SB3 2.9 has no actor-class argument, so ``ICCTSACPolicy.make_actor`` builds an
``ICCTActor``: the tree gives the pre-tanh mean of SB3's squashed Gaussian and each leaf a
learned log-std, routed like the mean. The deterministic action is ``tanh(mean)`` rescaled
to the action box: the IR's ``tanh_affine`` transform of the leaf output.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.type_aliases import PyTorchObs
from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN, Actor, SACPolicy
from torch import Tensor, nn

from ..models import ICCT
from .errors import TrainError

# The reference scripts' shared SAC settings (notes/reference-code.md); batch size and
# learning_starts are per environment there (InvertedPendulum: 1024 and 10k).
SAC_DEFAULTS: dict[str, Any] = {"learning_rate": 5e-4, "batch_size": 256, "tau": 0.01,
                                "gamma": 0.99, "train_freq": 1, "gradient_steps": 1,
                                "learning_starts": 1000, "buffer_size": 1_000_000,
                                "ent_coef": "auto"}


class ICCTActor(Actor):
    """An SB3 SAC actor whose mean and log-std come from an ICCT."""

    def __init__(self, *args: Any, tree_kwargs: dict[str, Any], **kwargs: Any) -> None:
        if kwargs.get("use_sde"):
            raise TrainError("an ICCT actor does not support gSDE (use_sde)")
        kwargs["net_arch"] = []
        super().__init__(*args, **kwargs)
        del self.mu, self.log_std
        action_dim = int(self.action_space.shape[0])
        self.tree = ICCT(self.features_dim, action_dim, **tree_kwargs)
        self.leaf_log_std = nn.Parameter(torch.zeros(self.tree.leaves, action_dim))

    def get_action_dist_params(self, obs: PyTorchObs) -> tuple[Tensor, Tensor, dict[str, Tensor]]:
        features = self.extract_features(obs, self.features_extractor)
        weight, mean = self.tree.forward_leaves(features)
        log_std = torch.clamp(weight @ self.leaf_log_std, LOG_STD_MIN, LOG_STD_MAX)
        return mean, log_std, {}


class ICCTSACPolicy(SACPolicy):
    """SACPolicy with an ICCT actor; ``tree_kwargs`` go to ``ICCT`` (leaves, features, ...)."""

    def __init__(self, *args: Any, tree_kwargs: dict[str, Any] | None = None,
                 **kwargs: Any) -> None:
        self.tree_kwargs = dict(tree_kwargs or {"leaves": 4, "features": 2})
        kwargs.setdefault("net_arch", {"pi": [], "qf": [256, 256]})
        super().__init__(*args, **kwargs)
        if self.actor.tree.l1 > 0:
            self.actor.optimizer.register_step_pre_hook(self._add_l1_gradient)

    def make_actor(self, features_extractor: Any = None) -> ICCTActor:
        actor_kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        return ICCTActor(**actor_kwargs, tree_kwargs=self.tree_kwargs).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "tree_kwargs": self.tree_kwargs}

    def _add_l1_gradient(self, *_: Any) -> None:
        """ICCT-L1-sparse: the actor step also descends the routing-weighted L1 penalty."""
        tree = self.actor.tree
        penalty = tree.l1_penalty()
        if penalty.requires_grad:
            (grad,) = torch.autograd.grad(penalty, tree.leaf_weight)
            tree.leaf_weight.grad = grad if tree.leaf_weight.grad is None \
                else tree.leaf_weight.grad + grad


def make_sac(env: gym.Env, *, leaves: int, features: int | None, seed: int | None = None,
             tree_kwargs: dict[str, Any] | None = None, **sac_kwargs: Any) -> SAC:
    """An SB3 SAC agent with an ICCT actor of ``leaves`` leaves and ``features``-feature
    leaves (None: complete), the other settings from ``SAC_DEFAULTS``."""
    if not isinstance(env.action_space, gym.spaces.Box):
        raise TrainError(f"SAC needs a continuous (Box) action space, got {env.action_space}")
    tree = {"leaves": leaves, "features": features, **(tree_kwargs or {})}
    settings = {**SAC_DEFAULTS, **sac_kwargs}
    policy_kwargs = {"tree_kwargs": tree, **settings.pop("policy_kwargs", {})}
    return SAC(ICCTSACPolicy, env, seed=seed, policy_kwargs=policy_kwargs, verbose=0,
               device="cpu", **settings)
