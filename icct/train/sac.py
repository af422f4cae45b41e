"""SAC with an ICCT actor (the critic stays an MLP).

SB3 2.9 has no actor-class argument, so ``ICCTSACPolicy.make_actor`` builds an
``ICCTActor``: the tree gives the pre-tanh mean of SB3's squashed Gaussian and a log-std
that is learned per leaf and routed like the mean (``log_std="leaf"``) or one for the whole
tree (``"shared"``). The deterministic action is ``tanh(mean)`` rescaled to the action box:
the IR's ``tanh_affine`` transform of the leaf output.

The actor's parameters are in two groups with their own learning rates (``lr_scales``,
factors of SB3's learning rate): ``"nodes"`` (node weights, comparators, steepness and the
leaves' feature selectors: what decides the tree's structure) and ``"leaves"`` (the leaf
controllers' coefficients, biases or values and the log-stds). The leaf gains a pendulum
needs are about 10, and Adam moves a parameter by about one learning rate per step, so at
SAC's usual 5e-4 the leaves alone need some 10^4 updates to get there (bench/train_recipe.py
measures what the factor does).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN, Actor, SACPolicy
from torch import Tensor, nn

from ..models import ICCT
from ..recipe import LOG_STDS
from .errors import TrainError

# The reference scripts' shared SAC settings (notes/reference-code.md); batch size and
# learning_starts are per environment there (InvertedPendulum: 1024 and 10k).
SAC_DEFAULTS: dict[str, Any] = {
    "learning_rate": 5e-4,
    "batch_size": 256,
    "tau": 0.01,
    "gamma": 0.99,
    "train_freq": 1,
    "gradient_steps": 1,
    "learning_starts": 1000,
    "buffer_size": 1_000_000,
    "ent_coef": "auto",
}
NODE_PARAMETERS = ("node_weight", "comparator", "alpha", "leaf_selector")


class ICCTActor(Actor):
    """An SB3 SAC actor whose mean and log-std come from an ICCT."""

    def __init__(
        self, *args: Any, tree_kwargs: dict[str, Any], log_std: str = "leaf", **kwargs: Any
    ) -> None:
        if kwargs.get("use_sde"):
            raise TrainError("an ICCT actor does not support gSDE (use_sde)")
        if log_std not in LOG_STDS:
            raise TrainError(f"log_std must be one of {', '.join(LOG_STDS)}, got {log_std!r}")
        kwargs["net_arch"] = []
        super().__init__(*args, **kwargs)
        del self.mu, self.log_std
        action_dim = int(self.action_space.shape[0])
        self.tree = ICCT(self.features_dim, action_dim, **tree_kwargs)
        self.log_std_kind = log_std
        rows = self.tree.leaves if log_std == "leaf" else 1
        self.leaf_log_std = nn.Parameter(torch.zeros(rows, action_dim))

    def get_action_dist_params(self, obs: PyTorchObs) -> tuple[Tensor, Tensor, dict[str, Tensor]]:
        features = self.extract_features(obs, self.features_extractor)
        weight, mean = self.tree.forward_leaves(features)
        if self.log_std_kind == "leaf":
            log_std = weight @ self.leaf_log_std
        else:
            log_std = self.leaf_log_std.expand(mean.shape[0], -1)
        return mean, torch.clamp(log_std, LOG_STD_MIN, LOG_STD_MAX), {}

    def parameter_groups(self) -> dict[str, list[nn.Parameter]]:
        """The actor's parameters as ``nodes`` (structure) and ``leaves`` (controllers)."""
        groups: dict[str, list[nn.Parameter]] = {"nodes": [], "leaves": []}
        for name, p in self.named_parameters():
            short = name.rsplit(".", 1)[-1]
            groups["nodes" if short in NODE_PARAMETERS else "leaves"].append(p)
        return groups


def _scale_lr(optimizer: torch.optim.Optimizer, up: bool) -> None:
    """Before a step: each group's lr times its ``lr_scale``; after it: the lr SB3 set."""
    for group in optimizer.param_groups:
        if up:
            group["base_lr"] = group["lr"]
            group["lr"] = group["lr"] * group.get("lr_scale", 1.0)
        else:
            group["lr"] = group.pop("base_lr", group["lr"])


class ICCTSACPolicy(SACPolicy):
    """SACPolicy with an ICCT actor; ``tree_kwargs`` go to ``ICCT`` (leaves, features, ...),
    ``log_std`` to the actor and ``lr_scales`` ({"nodes": f, "leaves": g}) multiply SB3's
    learning rate for those parameter groups of the actor."""

    actor: ICCTActor  # built by make_actor

    def __init__(
        self,
        *args: Any,
        tree_kwargs: dict[str, Any] | None = None,
        log_std: str = "leaf",
        lr_scales: dict[str, float] | None = None,
        **kwargs: Any,
    ) -> None:
        self.tree_kwargs = dict(tree_kwargs or {"leaves": 4, "features": 2})
        self.log_std = log_std
        self.lr_scales = {"nodes": 1.0, "leaves": 1.0, **(lr_scales or {})}
        for name, scale in self.lr_scales.items():
            if name not in ("nodes", "leaves") or not scale > 0:
                raise TrainError(
                    f"learning-rate scales are positive factors for 'nodes' and "
                    f"'leaves', got {name!r}: {scale!r}"
                )
        kwargs.setdefault("net_arch", {"pi": [], "qf": [256, 256]})
        super().__init__(*args, **kwargs)
        if self.actor.tree.l1 > 0:
            self.actor.optimizer.register_step_pre_hook(self._add_l1_gradient)

    def _build(self, lr_schedule: Schedule) -> None:
        super()._build(lr_schedule)
        groups = self.actor.parameter_groups()
        self.actor.optimizer = self.optimizer_class(  # type: ignore[call-arg]  # SB3 types it as Optimizer, no lr
            [
                {"params": groups[name], "lr_scale": self.lr_scales[name]}
                for name in groups
                if groups[name]
            ],
            lr=lr_schedule(1),
            **self.optimizer_kwargs,
        )
        # SB3 sets every group's lr to its schedule before each update; the hooks apply
        # the factors around each optimizer step only.
        self.actor.optimizer.register_step_pre_hook(lambda opt, *_: _scale_lr(opt, True))
        self.actor.optimizer.register_step_post_hook(lambda opt, *_: _scale_lr(opt, False))

    def make_actor(self, features_extractor: Any = None) -> ICCTActor:
        actor_kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        return ICCTActor(**actor_kwargs, tree_kwargs=self.tree_kwargs, log_std=self.log_std).to(
            self.device
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {
            **super()._get_constructor_parameters(),
            "tree_kwargs": self.tree_kwargs,
            "log_std": self.log_std,
            "lr_scales": self.lr_scales,
        }

    def _add_l1_gradient(self, *_: Any) -> None:
        """ICCT-L1-sparse: the actor step also descends the routing-weighted L1 penalty."""
        tree = self.actor.tree
        penalty = tree.l1_penalty()
        if penalty.requires_grad:
            (grad,) = torch.autograd.grad(penalty, tree.leaf_weight)
            tree.leaf_weight.grad = (
                grad if tree.leaf_weight.grad is None else tree.leaf_weight.grad + grad
            )


def make_sac(
    env: gym.Env,
    *,
    leaves: int,
    features: int | None,
    seed: int | None = None,
    tree_kwargs: dict[str, Any] | None = None,
    log_std: str = "leaf",
    lr_scales: dict[str, float] | None = None,
    critic: tuple[int, ...] = (256, 256),
    **sac_kwargs: Any,
) -> SAC:
    """An SB3 SAC agent with an ICCT actor of ``leaves`` leaves and ``features``-feature
    leaves (None: complete), a critic with ``critic`` hidden units, the other settings from
    ``SAC_DEFAULTS``."""
    if not isinstance(env.action_space, gym.spaces.Box):
        raise TrainError(f"SAC needs a continuous (Box) action space, got {env.action_space}")
    tree = {"leaves": leaves, "features": features, **(tree_kwargs or {})}
    settings = {**SAC_DEFAULTS, **sac_kwargs}
    policy_kwargs = {
        "tree_kwargs": tree,
        "log_std": log_std,
        "lr_scales": lr_scales,
        "net_arch": {"pi": [], "qf": list(critic)},
        **settings.pop("policy_kwargs", {}),
    }
    return SAC(
        ICCTSACPolicy,
        env,
        seed=seed,
        policy_kwargs=policy_kwargs,
        verbose=0,
        device="cpu",
        **settings,
    )
