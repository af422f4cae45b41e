"""What every ``icct`` command shares: the usage error, JSON printing, and how numbers and
names from input files are shown (``icct.display``: exact numbers, escaped names)."""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Callable, Sequence
from typing import Any, NoReturn, Protocol, TextIO

from ..display import name_text, number, printable, unit_text
from ..errors import IcctError
from ..files import write_atomic, write_text_atomic
from ..ir import IRError, Policy, dumps
from ..specs import parse_number

EXIT_USAGE = 2
EXIT_INTERNAL = 4
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, as a shell reports a tool ended by a closed pipe

Handler = Callable[[argparse.Namespace], int]


class UsageError(IcctError):
    """A bad command line; reported like any other bad input."""


class HelpFormatter(argparse.HelpFormatter):
    """Help that states every option's default, unless its text already does or there is
    none to state (a flag that is off, an option that is unset)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        unset = any(action.default is v for v in (None, False, argparse.SUPPRESS))
        if not action.option_strings or unset or "default" in text:
            return action.help
        return f"{text} (default: %(default)s)".lstrip()


class Parser(argparse.ArgumentParser):
    """An argument parser that raises UsageError instead of exiting, and whose help shows
    the defaults."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


class AddCommand(Protocol):
    """Adds a sub-command that takes a POLICY argument and runs ``handler``."""

    def __call__(self, name: str, handler: Handler, help_text: str) -> argparse.ArgumentParser: ...


def add_plain(sub: Any, name: str, handler: Handler, help_text: str) -> argparse.ArgumentParser:
    """A sub-command of ``sub`` without the POLICY argument (it takes a run directory or
    nothing), with ``--debug`` like every command."""
    p = sub.add_parser(name, help=help_text, description=help_text)
    p.add_argument("--debug", action="store_true", help="also show the traceback of an error")
    p.set_defaults(handler=handler)
    return p


_WHOLE = re.compile(r"[+-]?[0-9]+", re.ASCII)


def int_at_least(low: int) -> Callable[[str], int]:
    """An argparse type: a whole number >= ``low`` in ASCII digits (``int`` would also take
    ``1_000``, `` 5 `` and other scripts' digits), with a message saying so otherwise."""

    def parse(text: str) -> int:
        if not _WHOLE.fullmatch(text) or len(text) > 30:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")
        value = int(text)
        if value < low:
            raise argparse.ArgumentTypeError(f"must be at least {low}, got {value}")
        return value

    return parse


def horizon_steps(text: str) -> int | None:
    """An argparse type: a whole number of closed-loop steps, or ``inf`` (None: forever)."""
    if text.strip().lower() == "inf":
        return None
    if not _WHOLE.fullmatch(text) or text.startswith(("+", "-")) or len(text) > 30:
        raise argparse.ArgumentTypeError(f"expected a whole number of steps or inf, got {text!r}")
    return int(text)


def number_at_least(low: float, *, strict: bool = False) -> Callable[[str], float]:
    """An argparse type: a finite number (the files' rules, ``icct.specs.parse_number``)
    >= ``low`` (> ``low`` when ``strict``)."""

    def parse(text: str) -> float:
        try:
            value = parse_number(text, "value", finite=True)
        except IRError:
            raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}") from None
        if value < low or (strict and value == low):
            raise argparse.ArgumentTypeError(
                f"must be {'above' if strict else 'at least'} {number(low)}, got {text}"
            )
        return value

    return parse


def json_number(x: float) -> float | None:
    """JSON has no NaN or infinity: such values are written as null."""
    return float(x) if math.isfinite(x) else None


def json_text(value: Any) -> str:
    """Indented JSON; characters that are not printable escaped (still the same strings)."""
    return printable(json.dumps(value, indent=2, ensure_ascii=False, allow_nan=False), "\n")


def print_json(value: Any) -> None:
    print(json_text(value))


def write_text(text: str, out: str | None) -> None:
    """Write to ``out`` atomically, or to stdout when ``out`` is None or '-'."""
    if out is None or out == "-":
        sys.stdout.write(text)
    else:
        write_text_atomic(out, text)


def write_bytes(data: bytes, out: str | None, binary: bool = True) -> None:
    """Write ``data`` to ``out`` atomically (``icct.files.write_atomic``), or stdout
    (refused for ``binary`` data when stdout is a terminal)."""
    if out is None or out == "-":
        if binary and sys.stdout.isatty():
            raise UsageError("refusing to write a PNG to a terminal: give -o FILE")
        sys.stdout.buffer.write(data)
        sys.stdout.flush()
        return
    write_atomic(out, data)


def write_policy(policy: Policy, out: str | None) -> None:
    write_text(dumps(policy), out)


def count(n: int, one: str, many: str | None = None) -> str:
    return f"{n} {one if n == 1 else many or one + 's'}"


def fmt(x: float | None) -> str:
    return "unbounded" if x is None else number(x)


def with_unit(text: str, unit: str) -> str:
    """``text`` followed by ``unit`` (escaped), if there is one."""
    return f"{text} {unit_text(unit)}" if unit else text


def named(policy: Policy, x: Sequence[float]) -> str:
    """``name = value unit, ...`` of one input, every value exact (it reads back as the
    same double, so pasting it into ``icct eval`` replays the result)."""
    return ", ".join(
        with_unit(f"{name_text(inp.name)} = {number(v)}", inp.unit)
        for inp, v in zip(policy.inputs, x, strict=True)
    )


class PrintableStream:
    """A text stream that shows every non-printable character but the line break as an
    escape (``icct.display``): the last guard between file content and a terminal."""

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        self._stream.write(printable(text, "\n"))
        return len(text)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)
