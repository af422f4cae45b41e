"""What every ``icct`` command shares: the usage error, JSON printing, number formatting."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn, Protocol

from ..ir import Policy, dumps
from ..ir.jsonio import write_text_atomic

EXIT_USAGE = 2
EXIT_INTERNAL = 4

Handler = Callable[[argparse.Namespace], int]


class UsageError(Exception):
    """A bad command line; reported like any other bad input."""


class Parser(argparse.ArgumentParser):
    """An argument parser that raises UsageError instead of exiting."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


class AddCommand(Protocol):
    """Adds a sub-command that takes a POLICY argument and runs ``handler``."""

    def __call__(self, name: str, handler: Handler, help_text: str) -> argparse.ArgumentParser:
        ...


def add_plain(sub: Any, name: str, handler: Handler,
              help_text: str) -> argparse.ArgumentParser:
    """A sub-command of ``sub`` without the POLICY argument (it takes a run directory or
    nothing), with ``--debug`` like every command."""
    p = sub.add_parser(name, help=help_text, description=help_text)
    p.add_argument("--debug", action="store_true", help="also show the traceback of an error")
    p.set_defaults(handler=handler)
    return p


def int_at_least(low: int) -> Callable[[str], int]:
    """An argparse type: a whole number >= ``low``, with a message saying so otherwise."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") \
                from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be at least {low}, got {value}")
        return value
    return parse


def json_number(x: float) -> float | None:
    """JSON has no NaN or infinity: such values are written as null."""
    return float(x) if math.isfinite(x) else None


def print_json(value: Any) -> None:
    print(json.dumps(value, indent=2, ensure_ascii=False, allow_nan=False))


def write_text(text: str, out: str | None) -> None:
    """Write to ``out`` atomically, or to stdout when ``out`` is None or '-'."""
    if out is None or out == "-":
        sys.stdout.write(text)
    else:
        write_text_atomic(out, text)


def write_bytes(data: bytes, out: str | None, binary: bool = True) -> None:
    """Write ``data`` to ``out`` atomically (temporary file renamed over it), or stdout
    (refused for ``binary`` data when stdout is a terminal)."""
    if out is None or out == "-":
        if binary and sys.stdout.isatty():
            raise UsageError("refusing to write a PNG to a terminal: give -o FILE")
        sys.stdout.buffer.write(data)
        sys.stdout.flush()
        return
    target = Path(out)
    if target.is_dir():
        raise OSError(21, "is a directory", out)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent or ".")
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror, out) from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_policy(policy: Policy, out: str | None) -> None:
    write_text(dumps(policy), out)


def count(n: int, one: str, many: str | None = None) -> str:
    return f"{n} {one if n == 1 else many or one + 's'}"


def fmt(x: float | None) -> str:
    return "unbounded" if x is None else repr(x)
