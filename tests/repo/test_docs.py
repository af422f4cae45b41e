"""The README's promises that a program can check: the two commands up front, every
command line it shows parses with today's options, its pictures exist, the licence."""

from __future__ import annotations

import re
import shlex
import tomllib
from pathlib import Path

import pytest

from icct.cli import _attach_values, build_parser

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _command_lines() -> list[str]:
    lines = []
    for block in re.findall(r"```sh\n(.*?)```", README, re.S):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split("  #", 1)[0].strip()
            if line.startswith("icct "):
                lines.append(line)
    return lines


def test_the_two_commands_are_in_the_first_lines() -> None:
    head = "\n".join(README.splitlines()[:25])
    assert "make demo" in head and "make test" in head


@pytest.mark.parametrize("line", _command_lines())
def test_every_command_line_in_the_readme_parses(line: str) -> None:
    argv = shlex.split(re.sub(r"\s*\[[^\]]*\]", "", line))[1:]
    build_parser().parse_args(_attach_values(argv))


def test_the_pictures_exist() -> None:
    images = re.findall(r'<img src="([^"]+)"', README)
    assert images and all((ROOT / path).is_file() for path in images)


def test_the_licence_file_matches_pyproject() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["license"] == {"text": "MIT"}
    assert (ROOT / "LICENSE").read_text().startswith("MIT License\n")
