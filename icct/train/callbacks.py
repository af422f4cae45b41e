"""Training callbacks: periodic deterministic evaluation and a text progress bar."""

from __future__ import annotations

import sys
from typing import Any, TextIO

from stable_baselines3.common.callbacks import BaseCallback

from ..progress import Progress
from .rollout import run_episodes


class EvaluationCallback(BaseCallback):
    """Every ``every`` steps (and at the end) runs ``episodes`` deterministic episodes on a
    fresh ``env_id`` (seeds ``seed``, ``seed+1``, ...) and records their returns; optionally
    draws a progress bar on ``stream``."""

    def __init__(self, env_id: str, every: int, episodes: int, seed: int, total: int,
                 stream: TextIO | None = sys.stderr) -> None:
        super().__init__()
        self.env_id, self.every, self.episodes, self.seed = env_id, every, episodes, seed
        self.evaluations: list[dict[str, Any]] = []
        self.bar = Progress("training", total, stream, unit="steps")

    def evaluate(self) -> None:
        def act(obs: Any) -> Any:
            return self.model.predict(obs, deterministic=True)[0]

        returns = run_episodes(self.env_id, act, self.episodes, self.seed)
        self.evaluations.append({"step": int(self.num_timesteps), "returns": returns,
                                 "mean": sum(returns) / len(returns)})

    def _on_training_start(self) -> None:
        self.bar.restart_clock()

    def _on_step(self) -> bool:
        if self.num_timesteps % self.every == 0:
            self.evaluate()
        self._progress()
        return True

    def _on_training_end(self) -> None:
        if not self.evaluations or self.evaluations[-1]["step"] != self.num_timesteps:
            self.evaluate()
        self._progress()

    def _progress(self) -> None:
        last = f"eval {self.evaluations[-1]['mean']:.1f}" if self.evaluations else ""
        self.bar.update(int(self.num_timesteps), last)
