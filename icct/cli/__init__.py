"""The ``icct`` command.

Every bad argument or file ends with exit status 2 and one line ``icct: error: ...`` on
stderr (plus the traceback with ``--debug``); a bug in icct ends with status 4 and one line
``icct: internal error ...``. Output files are written atomically, so a failed command
never leaves a half-written file. Each group of commands lives in its own module and adds
itself with ``register``.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from .. import __version__
from ..display import printable
from ..errors import IcctError
from . import (
    closed_loop_commands,
    export_commands,
    ir_commands,
    pnt_commands,
    review_commands,
    sweep_commands,
    train_commands,
    verify_commands,
)
from .common import (
    EXIT_BROKEN_PIPE,
    EXIT_INTERNAL,
    EXIT_USAGE,
    Handler,
    Parser,
    PrintableStream,
)

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="icct",
        description="Verify, render and compile tree policies stored in the icct tree IR (JSON).",
    )
    parser.add_argument("--version", action="version", version=f"icct {__version__}")
    common = Parser(add_help=False)
    common.add_argument("--debug", action="store_true", help="also show the traceback of an error")
    parser.add_argument("--debug", action="store_true", help="also show the traceback of an error")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True

    def command(name: str, handler: Handler, help_text: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text, description=help_text, parents=[common])
        p.add_argument("policy", metavar="POLICY", help="policy file (icct tree IR, JSON)")
        p.set_defaults(handler=handler)
        return p

    ir_commands.register(command)
    verify_commands.register(command)
    export_commands.register(command)
    train_commands.register(command, sub)
    closed_loop_commands.register(command)
    pnt_commands.register(command, sub)
    review_commands.register(command)
    sweep_commands.register(command, sub)
    return parser


# Options whose value may start with "-" (``--allowed -1:1``, ``--point x=-2,...``), which
# argparse would otherwise take for an option: attached as ``--allowed=-1:1``.
_SIGNED_VALUES = frozenset(
    {"--allowed", "--box", "--domain", "--fix", "--highlight", "--input", "--point"}
)


def _attach_values(argv: list[str]) -> list[str]:
    out: list[str] = []
    it = iter(argv)
    for arg in it:
        if arg in _SIGNED_VALUES:
            value = next(it, None)
            out.append(arg if value is None else f"{arg}={value}")
        else:
            out.append(arg)
    return out


def _fail(message: str, status: int, debug: bool) -> int:
    if debug:
        import traceback

        traceback.print_exc()
    print(f"icct: {printable(message)}", file=sys.stderr)  # one line, whatever the message
    return status


def _broken_pipe() -> int:
    """The reader of stdout went away (``icct ... | head``): stop quietly, as Unix tools
    do, with the status of a process ended by SIGPIPE."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # nothing left to flush at exit
    except (OSError, ValueError):
        pass
    return EXIT_BROKEN_PIPE


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (2 for any bad input)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    stdout = sys.stdout
    sys.stdout = PrintableStream(stdout)
    try:
        args = build_parser().parse_args(_attach_values(argv))
        status = int(args.handler(args))
        sys.stdout.flush()
        return status
    except BrokenPipeError:
        return _broken_pipe()
    except IcctError as exc:
        return _fail(f"error: {exc}", EXIT_USAGE, debug)
    except OSError as exc:
        where = f" {exc.filename!r}" if exc.filename else ""
        return _fail(f"error: cannot write{where}: {exc.strerror or exc}", EXIT_USAGE, debug)
    except KeyboardInterrupt:
        return _fail("interrupted", 130, debug)
    except Exception as exc:  # a bug, not bad input: say so, in one line
        return _fail(
            f"internal error (please report; --debug shows the traceback): "
            f"{type(exc).__name__}: {exc}",
            EXIT_INTERNAL,
            debug,
        )
    finally:
        sys.stdout = stdout


if __name__ == "__main__":
    sys.exit(main())
