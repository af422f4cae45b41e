"""Training callbacks: periodic deterministic evaluation with a text progress bar, and the
data-dependent initialisation of the tree's thresholds."""

from __future__ import annotations

import sys
from typing import Any, TextIO

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from ..models import ICCT, IDCT
from ..progress import Progress
from .rollout import run_episodes
from .to_ir import tree_of


class EvaluationCallback(BaseCallback):
    """Every ``every`` steps (and at the end) runs ``episodes`` deterministic episodes on a
    fresh ``env_id`` (seeds ``seed``, ``seed+1``, ...) and records their returns; optionally
    draws a progress bar on ``stream``. With ``keep_best`` it also keeps a copy of the
    policy's parameters at the best mean return so far (ties: the later), which
    ``restore_best`` puts back; with ``stop_return`` training stops at the first evaluation
    whose mean reaches it."""

    def __init__(
        self,
        env_id: str,
        every: int,
        episodes: int,
        seed: int,
        total: int,
        stream: TextIO | None = sys.stderr,
        keep_best: bool = False,
        stop_return: float | None = None,
    ) -> None:
        super().__init__()
        self.stop_return = stop_return
        self.env_id, self.every, self.episodes, self.seed = env_id, every, episodes, seed
        self.evaluations: list[dict[str, Any]] = []
        self.bar = Progress("training", total, stream, unit="steps")
        self.keep_best = keep_best
        self.best: tuple[float, int, dict[str, torch.Tensor]] | None = None

    def evaluate(self) -> None:
        def act(obs: Any) -> Any:
            return self.model.predict(obs, deterministic=True)[0]

        returns = run_episodes(self.env_id, act, self.episodes, self.seed)
        mean = sum(returns) / len(returns)
        step = int(self.num_timesteps)
        self.evaluations.append({"step": step, "returns": returns, "mean": mean})
        if self.keep_best and (self.best is None or mean >= self.best[0]):
            state = {k: v.detach().clone() for k, v in self.model.policy.state_dict().items()}
            self.best = (mean, step, state)

    def restore_best(self) -> int | None:
        """Put the kept parameters back into the model; the step they are from (None when
        nothing was kept)."""
        if self.best is None:
            return None
        self.model.policy.load_state_dict(self.best[2])
        return self.best[1]

    def _on_training_start(self) -> None:
        self.bar.restart_clock()

    def _on_step(self) -> bool:
        if self.num_timesteps % self.every == 0:
            self.evaluate()
            if self.stop_return is not None and self.evaluations[-1]["mean"] >= self.stop_return:
                self._progress()
                return False
        self._progress()
        return True

    def _on_training_end(self) -> None:
        if not self.evaluations or self.evaluations[-1]["step"] != self.num_timesteps:
            self.evaluate()
        self._progress()

    def _progress(self) -> None:
        last = f"eval {self.evaluations[-1]['mean']:.1f}" if self.evaluations else ""
        self.bar.update(int(self.num_timesteps), last)


def median_splits(tree: ICCT | IDCT, X: np.ndarray) -> None:
    """Every node's threshold moved to the median of its feature over the rows of ``X`` that
    reach it (root first, each node's rows routed by the thresholds already moved), keeping
    its feature and direction: every split then divides the states seen so far in half."""
    with torch.no_grad():
        rows = [np.ones(len(X), dtype=bool)]
        for i in range(tree.n_nodes):
            k = int(tree.node_weight[i].abs().argmax())
            w = float(tree.node_weight[i, k])
            mine = rows[i]
            if mine.any() and w != 0:
                tree.comparator[i] = w * float(np.median(X[mine, k]))
            alpha = float(tree.alpha[i])
            left = alpha * (w * X[:, k] - float(tree.comparator[i])) >= 0
            rows += [mine & left, mine & ~left]


class MedianSplits(BaseCallback):
    """Once ``at`` steps are in the replay buffer (the end of SAC's random steps), sets the
    tree's thresholds by ``median_splits`` on the observations so far."""

    def __init__(self, at: int) -> None:
        super().__init__()
        self.at = max(at, 1)

    def _on_step(self) -> bool:
        # Called before the step's transition is stored, and before any update (SAC
        # updates once more than ``at`` steps are in): the buffer holds ``at`` steps.
        if self.num_timesteps == self.at + 1:
            assert isinstance(self.model, OffPolicyAlgorithm)  # SAC, made by make_sac
            buffer = self.model.replay_buffer
            assert buffer is not None  # SAC makes it before learning starts
            X = buffer.observations[: buffer.pos].reshape(buffer.pos, -1).astype(np.float64)
            median_splits(tree_of(self.model), X)
        return True
