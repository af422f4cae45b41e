"""A plain-text progress bar on a stream (neither rich nor tqdm is a dependency of icct).

On a terminal the bar redraws in place; on a file or pipe it writes a line every 10 %.
"""

from __future__ import annotations

import time
from typing import TextIO


class Progress:
    """``label [#####.....] done/total  info`` for ``total`` steps on ``stream``."""

    def __init__(self, label: str, total: int, stream: TextIO | None) -> None:
        self.label, self.total, self.stream = label, max(total, 1), stream
        self.done, self._shown, self._start = 0, -1, time.perf_counter()

    def advance(self, info: str = "") -> None:
        self.done += 1
        if self.stream is None:
            return
        tenth = 10 * self.done // self.total
        tty = self.stream.isatty()
        if not tty and (tenth == self._shown and self.done < self.total):
            return
        self._shown = tenth
        filled = 30 * self.done // self.total
        elapsed = time.perf_counter() - self._start
        line = (f"{self.label} [{'#' * filled}{'.' * (30 - filled)}] {self.done}/{self.total}"
                f" {elapsed:.0f}s {info}")
        self.stream.write(("\r" + line) if tty else line + "\n")
        if tty and self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()
