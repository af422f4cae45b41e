"""The training recipe: what a run is trained (or distilled) with (``config.json``) and the
defaults of ``icct train``, ``icct distill`` and ``icct demo``; the SAC defaults are the
recipe chosen by bench/train_recipe.py. Imports neither torch
nor stable-baselines3 (``icct.train`` does), so the command line can show the defaults.
"""

from __future__ import annotations

from dataclasses import dataclass

ALGOS = ("sac", "ppo")
DEMO_STEPS = 20_000  # icct demo / make demo: at most this many steps (it stops once solved)
# The demo's critic: half the time per step of the default [256, 256]; on seeds 0-9 it kept
# >= 950 on 9 of 10 (the default: 10 of 10), and seed 0, the demo's, balances at 8,000 steps.
DEMO_CRITIC = (64, 64)
ACTORS = ("tree", "mlp")
LOG_STDS = ("leaf", "shared")
CREDITS = ("chosen", "all")
SPLIT_INITS = ("random", "median")


@dataclass(frozen=True)
class TrainConfig:
    """What a run was trained with (written to ``config.json``)."""

    env_id: str
    algo: str = "sac"
    leaves: int = 4
    features: int | None = 2
    steps: int = 20_000
    seed: int = 0
    eval_every: int = 1_000  # steps between validation evaluations (the learning curve)
    eval_episodes: int = 5  # final evaluation episodes (seeds 10000+)
    validation_episodes: int = 3  # episodes of each validation evaluation (seeds 20000+)
    keep_best: bool = True  # the final tree is the best validated one, not the last
    stop_return: float | None = None  # stop once a validation mean return reaches this
    learning_starts: int = 1_000
    batch_size: int = 256
    learning_rate: float = 5e-4
    gumbel: bool = False
    l1: float = 0.0
    actor: str = "tree"
    # SAC with an ICCT actor only (see icct.train.sac and bench/train_recipe.py):
    leaf_lr: float | None = 5e-3  # learning rate of the leaf controllers (None: learning_rate)
    node_lr: float | None = 5e-3  # of the nodes and leaf feature selectors (None: same)
    alpha_init: float = 1.0  # initial node steepness alpha
    argmax_tau: float = 1.0  # temperature of the straight-through softmaxes
    credit: str = "chosen"  # which leaf coefficients learn: the "chosen" features' or "all"
    split_init: str = "random"  # thresholds as initialised, or "median" of the random steps
    log_std: str = "leaf"  # a log-std per leaf, or one "shared" by the whole tree
    critic: tuple[int, ...] = (256, 256)  # hidden units of each Q network
    gradient_steps: int = 2  # updates per environment step
    ent_coef_init: float = 0.1  # SAC's initial entropy coefficient (then learned)
    target_entropy: float | None = None  # None: SB3's -(action dimensions)

    def __post_init__(self) -> None:
        object.__setattr__(self, "critic", tuple(self.critic))

    def check(self) -> None:
        """TrainError naming the first bad setting."""
        from .models import check_leaves  # torch: only when a run is about to start
        from .train.errors import TrainError

        if self.algo not in ALGOS:
            raise TrainError(f"algo must be one of {', '.join(ALGOS)}, got {self.algo!r}")
        if self.actor not in ACTORS:
            raise TrainError(f"actor must be one of {', '.join(ACTORS)}, got {self.actor!r}")
        try:
            check_leaves(self.leaves)
        except ValueError as exc:
            raise TrainError(str(exc)) from None
        for name in (
            "steps",
            "eval_every",
            "eval_episodes",
            "validation_episodes",
            "batch_size",
            "gradient_steps",
        ):
            if getattr(self, name) < 1:
                raise TrainError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.features is not None and self.features < 0:
            raise TrainError(f"features must be >= 0, got {self.features}")
        for name in (
            "learning_rate",
            "leaf_lr",
            "node_lr",
            "alpha_init",
            "argmax_tau",
            "ent_coef_init",
        ):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise TrainError(f"{name} must be positive, got {value}")
        if self.credit not in CREDITS:
            raise TrainError(f"credit must be one of {', '.join(CREDITS)}, got {self.credit!r}")
        if self.split_init not in SPLIT_INITS:
            raise TrainError(
                f"split_init must be one of {', '.join(SPLIT_INITS)}, got {self.split_init!r}"
            )
        if self.log_std not in LOG_STDS:
            raise TrainError(f"log_std must be one of {', '.join(LOG_STDS)}, got {self.log_std!r}")
        if not self.critic or any(units < 1 for units in self.critic):
            raise TrainError(
                f"critic needs at least one layer of >= 1 units, got {list(self.critic)}"
            )


@dataclass(frozen=True)
class DistillConfig:
    """What a distillation run used (``config.json``; its TrainConfig fields let ``icct
    export`` and ``load_agent`` read the run like a training run)."""

    env_id: str
    expert: str
    leaves: int = 4
    features: int | None = 2
    seed: int = 0
    iterations: int = 4
    samples: int = 5_000
    epochs: int = 10
    batch_size: int = 512
    learning_rate: float = 1e-2
    restarts: int = 1
    validation_episodes: int = 3
    eval_episodes: int = 5
    finetune: int = 0
    algo: str = "sac"  # the SB3 wrapper: sac (ICCT) or ppo (IDCT); set from the action space

    def check(self) -> None:
        """TrainError naming the first bad setting."""
        from .models import check_leaves
        from .train.errors import TrainError

        try:
            check_leaves(self.leaves)
        except ValueError as exc:
            raise TrainError(str(exc)) from None
        for name in (
            "samples",
            "epochs",
            "batch_size",
            "restarts",
            "validation_episodes",
            "eval_episodes",
        ):
            if getattr(self, name) < 1:
                raise TrainError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.iterations < 0 or self.finetune < 0:
            raise TrainError("iterations and finetune must be >= 0")
        if self.features is not None and self.features < 0:
            raise TrainError(f"features must be >= 0, got {self.features}")
        if not self.learning_rate > 0:
            raise TrainError(f"learning_rate must be positive, got {self.learning_rate}")
