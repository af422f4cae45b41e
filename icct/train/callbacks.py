"""Training callbacks: periodic deterministic evaluation and a text progress bar."""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

from stable_baselines3.common.callbacks import BaseCallback

from .rollout import run_episodes


class EvaluationCallback(BaseCallback):
    """Every ``every`` steps (and at the end) runs ``episodes`` deterministic episodes on a
    fresh ``env_id`` (seeds ``seed``, ``seed+1``, ...) and records their returns; optionally
    draws a progress bar on ``stream``."""

    def __init__(self, env_id: str, every: int, episodes: int, seed: int, total: int,
                 stream: TextIO | None = sys.stderr) -> None:
        super().__init__()
        self.env_id, self.every, self.episodes, self.seed = env_id, every, episodes, seed
        self.total, self.stream = total, stream
        self.evaluations: list[dict[str, Any]] = []
        self._start = time.perf_counter()
        self._shown = -1

    def evaluate(self) -> None:
        def act(obs: Any) -> Any:
            return self.model.predict(obs, deterministic=True)[0]

        returns = run_episodes(self.env_id, act, self.episodes, self.seed)
        self.evaluations.append({"step": int(self.num_timesteps), "returns": returns,
                                 "mean": sum(returns) / len(returns)})

    def _on_training_start(self) -> None:
        self._start = time.perf_counter()

    def _on_step(self) -> bool:
        if self.num_timesteps % self.every == 0:
            self.evaluate()
        self._progress()
        return True

    def _on_training_end(self) -> None:
        if not self.evaluations or self.evaluations[-1]["step"] != self.num_timesteps:
            self.evaluate()
        self._progress(final=True)

    def _progress(self, final: bool = False) -> None:
        if self.stream is None:
            return
        percent = min(100, 100 * self.num_timesteps // max(self.total, 1))
        tty = self.stream.isatty()
        if percent == self._shown and (final or not tty):
            if final and tty:
                self.stream.write("\n")
            return
        if not final and not tty and percent % 10:
            return
        self._shown = percent
        rate = self.num_timesteps / max(time.perf_counter() - self._start, 1e-9)
        last = f"  eval {self.evaluations[-1]['mean']:.1f}" if self.evaluations else ""
        bar = "#" * (percent // 5) + "." * (20 - percent // 5)
        line = f"[{bar}] {percent:3d}% {self.num_timesteps}/{self.total} steps " \
               f"{rate:.0f}/s{last}"
        end = "\n" if final or not tty else ""
        self.stream.write(("\r" if tty else "") + line + end)
        self.stream.flush()
