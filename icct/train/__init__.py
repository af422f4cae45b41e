"""Training tree policies with stable-baselines3: SAC with an ICCT actor, PPO with an IDCT,
runs on disk, evaluation, and rollouts of IR policies.

Imports torch and stable-baselines3: only the ``train``/``export``/``rollout`` commands load it.
"""

from .callbacks import EvaluationCallback
from .environments import make_env
from .errors import TrainError
from .ppo import IDCTPolicy, make_ppo
from .rollout import rollout, run_episodes
from .runs import (
    TrainConfig,
    export_run,
    load_agent,
    load_config,
    make_agent,
    plot_learning_curve,
    torch_returns,
    train_run,
)
from .sac import ICCTActor, ICCTSACPolicy, make_sac
from .to_ir import export_agent, tree_of

__all__ = [
    "EvaluationCallback",
    "ICCTActor",
    "ICCTSACPolicy",
    "IDCTPolicy",
    "TrainConfig",
    "TrainError",
    "export_agent",
    "export_run",
    "load_agent",
    "load_config",
    "make_agent",
    "make_env",
    "make_ppo",
    "make_sac",
    "plot_learning_curve",
    "rollout",
    "run_episodes",
    "torch_returns",
    "train_run",
    "tree_of",
]
