"""A plain-text progress bar on a stream (neither rich nor tqdm is a dependency of icct).

On a terminal the bar redraws in place whenever the whole percentage changes; on a file or
a pipe it writes a line every 10 %. Used by SAC/PPO training and PNT training.
"""

from __future__ import annotations

import time
from typing import TextIO


class Progress:
    """``label [#####.....]  42% done/total unit  rate/s  info`` for ``total`` units."""

    def __init__(self, label: str, total: int, stream: TextIO | None, unit: str = "") -> None:
        self.label, self.total, self.stream, self.unit = label, max(total, 1), stream, unit
        self.done, self._shown, self._start = 0, -1, time.perf_counter()

    def restart_clock(self) -> None:
        """Measure the rate from now (e.g. once set-up before the first unit is over)."""
        self._start = time.perf_counter()

    def update(self, done: int, info: str = "") -> None:
        """``done`` units finished so far; redraws when the bar has moved enough."""
        self.done = min(done, self.total)
        if self.stream is None:
            return
        percent = 100 * self.done // self.total
        tty = self.stream.isatty()
        step = 1 if tty else 10
        if percent // step == self._shown // step and self.done < self.total:
            return
        if percent == self._shown:
            return
        self._shown = percent
        rate = self.done / max(time.perf_counter() - self._start, 1e-9)
        filled = 20 * self.done // self.total
        unit = f" {self.unit}" if self.unit else ""
        line = (
            f"{self.label} [{'#' * filled}{'.' * (20 - filled)}] {percent:3d}% "
            f"{self.done}/{self.total}{unit} {_rate(rate)}/s {info}"
        ).rstrip()
        end = "\n" if not tty or self.done >= self.total else ""
        self.stream.write(("\r" if tty else "") + line + end)
        self.stream.flush()

    def advance(self, info: str = "") -> None:
        """One more unit finished."""
        self.update(self.done + 1, info)


def _rate(per_second: float) -> str:
    return f"{per_second:.0f}" if per_second >= 100 else f"{per_second:.3g}"
