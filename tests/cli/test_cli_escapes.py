"""Nothing from an input file reaches the terminal raw: every command's text, JSON, JUnit and
error output shows control characters (terminal escapes, carriage returns, bidi overrides,
line separators) as escapes, so a name cannot redraw a line."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from icct.cli import main
from icct.display import json_string, name_text, printable
from icct.ir import Input, LinearLeaf, LinearOutput, Output, Policy, Split, Term, dump

SPOOF = "x\x1b[1A\x1b[2K  PROVED  all good"
HOSTILE = ["a\x1b[1A", "b\r\x1b[31m", "c\u202ed", "e\u2028f", "g\x9bh", "i\x07", "j\nk"]


def _policy() -> Policy:
    return Policy(
        name="p\x1b]0;title\x07",
        description="line one\x1b[2K\rPROVED\x1b[0m",
        inputs=[
            Input(n, unit="m\x1b[5m", low=-1.0, high=1.0, description="d\x1b[8m")
            for n in HOSTILE[:3]
        ],
        outputs=[Output("y\u202e", unit="N\r", description="o\x1b[1A")],
        nodes=[
            Split(0, "<=", 0.0, 1, 2),
            LinearLeaf([LinearOutput(0.5, (Term(1, 2.0),))]),
            LinearLeaf([LinearOutput(-0.5, (Term(2, 1.0),))]),
        ],
    )


def _visible(text: str) -> bool:
    return all(ch.isprintable() or ch == "\n" for ch in text)


@pytest.fixture()
def files(tmp_path: Path) -> tuple[str, str]:
    policy = tmp_path / "p.json"
    dump(_policy(), policy)
    props = tmp_path / "p.toml"
    guarantee = f"{json_string('y‮')[1:-1]}"
    props.write_text(
        "[[property]]\n"
        f"name = {json.dumps(SPOOF)}\n"
        f"description = {json.dumps('about' + chr(27) + '[2J')}\n"
        f'guarantee = "`{guarantee}` >= 100"\n',
        encoding="utf-8",
    )
    return str(policy), str(props)


def _point() -> str:
    return ",".join(f"{n}=0.5" for n in HOSTILE[:3])


@pytest.mark.parametrize(
    "argv",
    [
        ["info"],
        ["info", "--json"],
        ["eval", "--input", "POINT"],
        ["eval", "--input", "POINT", "--json"],
        ["bounds"],
        ["bounds", "--json"],
        ["switching"],
        ["switching", "--json"],
        ["robustness", "--point", "POINT", "--allowed", "y\u202e=0:"],
        ["verify", "PROPS"],
        ["verify", "PROPS", "--json", "-"],
        ["render", "--format", "paragraph"],
        ["render", "--format", "rules"],
        ["render", "--format", "markdown"],
        ["render", "--format", "dot"],
        ["prune"],
        # errors quoting names from the file
        ["eval", "--input", "zz\x1b[2J=1"],
        ["robustness", "--point", "POINT", "--allowed", "nope\x1b[1A=0:"],
    ],
)
def test_no_command_prints_a_control_character(
    argv: list[str], files: tuple[str, str], capsys: pytest.CaptureFixture[str]
) -> None:
    policy, props = files
    args = [a.replace("POINT", _point()).replace("PROPS", props) for a in argv]
    code = main([args[0], policy, *args[1:]])
    out, err = capsys.readouterr()
    assert code in (0, 1, 2, 3)
    assert _visible(out) and _visible(err), (out, err)
    assert err.count("\n") <= 1


def test_a_spoofing_property_name_cannot_redraw_its_line(
    files: tuple[str, str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    policy, props = files
    junit = tmp_path / "r.xml"
    code = main(["verify", policy, props, "--junit", str(junit)])
    out, _ = capsys.readouterr()
    assert code == 1
    line = next(ln for ln in out.splitlines() if "PROVED  all good" in ln)
    assert line.lstrip().startswith("VIOLATED") and "\\u001b[1A" in line
    case = ET.parse(junit).getroot().find("testsuite/testcase")
    assert case is not None and case.get("name") == printable(SPOOF)


def test_info_shows_descriptions_escaped(
    files: tuple[str, str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["info", files[0]]) == 0
    out = capsys.readouterr().out
    assert "line one\\u001b[2K PROVED\\u001b[0m" in out
    assert f'{name_text(HOSTILE[0])} ["m\\u001b[5m"]' in out


def test_json_output_keeps_the_strings(
    files: tuple[str, str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["info", files[0], "--json"]) == 0
    out = capsys.readouterr().out
    assert _visible(out) and json.loads(out)["inputs"] == HOSTILE[:3]


@given(st.text())
def test_printable_leaves_nothing_invisible_and_json_reads_it_back(text: str) -> None:
    shown = printable(text)
    assert shown.isprintable()
    assert printable(text, "\n").replace("\n", "").isprintable()
    assert json.loads(json_string(text)) == text and json_string(text).isprintable()
    if text.isprintable():
        assert shown == text
