"""The commands that show and compile a policy: render, codegen (each imports its part of
``export``, and graphviz or numpy with it, when it runs)."""

from __future__ import annotations

import argparse

from ..files import write_text_atomic
from ..ir import digest, load
from ..specs import parse_values
from .common import AddCommand, UsageError, write_bytes, write_text

PICTURES = ("svg", "png")
TEXTS = ("paragraph", "rules", "markdown")  # export.text's styles, by their names
FORMATS = ("dot", *PICTURES, *TEXTS)


def _precision(text: str) -> int | None:
    from export.numbers import MAX_DIGITS

    if text == "exact":
        return None
    value = int(text) if text.isascii() and text.isdigit() and len(text) <= 3 else 0
    if not 1 <= value <= MAX_DIGITS:
        raise UsageError(
            f"--precision: expected a number of significant digits from 1 to "
            f"{MAX_DIGITS} or 'exact', got {text!r}"
        )
    return value


def cmd_render(args: argparse.Namespace) -> int:
    from export import render, to_dot, to_text

    policy = load(args.policy)
    precision = _precision(args.precision)
    highlight = None
    if args.highlight is not None:
        if args.format in TEXTS:
            raise UsageError("--highlight is for the pictures (dot, svg, png)")
        values = parse_values(policy, args.highlight, finite=False, complete=True)
        highlight = [values[name] for name in policy.input_names]
    if args.format in TEXTS:
        write_text(to_text(policy, args.format, precision=precision), args.output)
    elif args.format == "dot":
        write_text(to_dot(policy, precision=precision, highlight=highlight), args.output)
    else:
        write_bytes(
            render(policy, args.format, precision=precision, highlight=highlight),
            args.output,
            binary=args.format == "png",
        )
    return 0


def cmd_codegen(args: argparse.Namespace) -> int:
    from pathlib import Path

    from export import generate_c, generate_python

    policy = load(args.policy)
    if args.lang == "python" and args.dtype != "double":
        raise UsageError("--dtype is for --lang c (generated Python computes in float64)")
    check = not args.no_domain_check
    if args.lang == "c":
        files = generate_c(
            policy, prefix=args.prefix, dtype=args.dtype, mode=args.mode, domain_check=check
        )
    else:
        files = generate_python(policy, prefix=args.prefix, mode=args.mode, domain_check=check)
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise UsageError(f"-o {args.output!r} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        write_text_atomic(out / name, text)
    written = ", ".join(str(out / name) for name in files)
    print(f"wrote {written} (policy {policy.name!r}, IR sha256 {digest(policy)[:16]}...)")
    return 0


def register(command: AddCommand) -> None:
    p = command(
        "render",
        cmd_render,
        "Draw a policy (Graphviz dot/svg/png) or write it as text (paragraphs, rules, Markdown).",
    )
    p.add_argument(
        "--format",
        required=True,
        choices=FORMATS,
        help="dot, svg, png (pictures), paragraph (sentences), rules or markdown",
    )
    p.add_argument(
        "--highlight",
        metavar="SPEC",
        help="colour the path and leaf of this input: name=value,... (every input)",
    )
    p.add_argument(
        "--precision",
        default="4",
        metavar="N",
        help="significant digits of numbers (default 4; thresholds get more when "
        "fewer would misstate a decision), or 'exact'",
    )
    p.add_argument("-o", "--output", metavar="FILE", help="write here (default: stdout)")

    p = command(
        "codegen",
        cmd_codegen,
        "Generate a standalone controller: C99 (<prefix>.h, <prefix>.c) or Python (<prefix>.py).",
    )
    p.add_argument("--lang", required=True, choices=("c", "python"))
    p.add_argument(
        "--dtype",
        default="double",
        choices=("double", "float"),
        help="C input/output type (default double; float takes the IR's branches "
        "for every float input)",
    )
    p.add_argument(
        "--prefix",
        default="policy",
        metavar="NAME",
        help="file and function prefix, a C identifier (default: policy)",
    )
    p.add_argument(
        "--mode",
        default="auto",
        choices=("auto", "nested", "table"),
        help="nested if/else, table-driven loop, or auto (default: nested code "
        "for trees small enough to compile in seconds, tables beyond)",
    )
    p.add_argument(
        "--no-domain-check",
        action="store_true",
        help="UNSAFE: leave out the input check, so the status is always 0 even "
        "for NaN or out-of-domain inputs (only where the caller guarantees "
        "finite in-domain inputs)",
    )
    p.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="DIR",
        help="directory for the generated files (created if missing)",
    )
