"""The text progress bar: a line every 10 % on files and pipes, in-place redraws on a tty."""

from __future__ import annotations

import io
from itertools import pairwise

from hypothesis import given
from hypothesis import strategies as st

from icct.progress import Progress


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


@given(total=st.integers(1, 500))
def test_a_file_gets_a_line_per_tenth_and_ends_at_the_total(total: int) -> None:
    out = io.StringIO()
    bar = Progress("work", total, out, unit="items")
    for _ in range(total):
        bar.advance("note")
    lines = out.getvalue().splitlines()
    percents = [int(line.split("]")[1].split("%")[0]) for line in lines]
    assert percents == sorted(set(percents))
    assert len(lines) <= 11
    assert lines[-1].startswith("work [####################] 100% ")
    assert f"{total}/{total} items" in lines[-1] and lines[-1].endswith("note")
    assert all(p // 10 != q // 10 for p, q in pairwise(percents))


def test_a_terminal_redraws_in_place_and_ends_with_a_newline() -> None:
    out = _Tty()
    bar = Progress("work", 200, out)
    for _ in range(200):
        bar.advance()
    text = out.getvalue()
    assert text.count("\n") == 1 and text.endswith("\n")
    assert text.count("\r") == 101  # one redraw per whole percent, 0% .. 100%


def test_no_stream_writes_nothing_and_overshoot_is_clamped() -> None:
    bar = Progress("work", 3, None)
    bar.update(10)
    assert bar.done == 3
