"""One name per thing on the command line, and help that states the defaults."""

from __future__ import annotations

import argparse
from collections.abc import Iterator

from export.text import STYLES
from icct.cli import build_parser


def _commands(
    parser: argparse.ArgumentParser, prefix: str = "icct"
) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield f"{prefix} {name}", sub
                yield from _commands(sub, f"{prefix} {name}")


COMMANDS = dict(_commands(build_parser()))
# the sub-commands other issues own and change (closed loop: issue 13, rollout: issue 15)
ELSEWHERE = {"icct closed-loop", "icct rollout"}


def test_every_default_is_in_the_help() -> None:
    missing = []
    for name, parser in COMMANDS.items():
        if name in ELSEWHERE:
            continue
        text = " ".join(parser.format_help().split())
        for action in parser._actions:
            if (
                not action.option_strings
                or action.default is None
                or action.default is False
                or action.default is argparse.SUPPRESS
            ):
                continue
            # the formatter's "(default: X)", or the help's own words ("default 4", "(default:
            # any free port)", "auto: ... (default)")
            stated = f"default: {action.default}" in text or "default" in (action.help or "")
            if not stated:
                missing.append(f"{name} {action.option_strings[-1]}")
    assert not missing


def test_output_files_are_minus_o_or_output_everywhere() -> None:
    for name, parser in COMMANDS.items():
        for action in parser._actions:
            strings = set(action.option_strings)
            if "-o" in strings or "--output" in strings or action.dest in ("output", "out"):
                assert strings == {"-o", "--output"}, (name, strings)


def test_render_formats_are_the_style_names_of_the_api() -> None:
    render = COMMANDS["icct render"]
    choices = next(a.choices for a in render._actions if a.dest == "format")
    assert set(STYLES) <= set(choices) and "text" not in choices


def test_exact_is_the_word_for_exact_numbers_in_the_api_too() -> None:
    from pathlib import Path

    import pytest

    from export import ExportError, to_dot, to_text
    from icct.ir import load

    p = load(Path(__file__).resolve().parents[2] / "examples" / "inverted_pendulum.json")
    assert to_text(p, precision="exact") == to_text(p, precision=None) != to_text(p, precision=1)
    assert to_dot(p, precision="exact") == to_dot(p, precision=None)
    with pytest.raises(ExportError, match="'exact'"):
        to_text(p, precision="Exact")
