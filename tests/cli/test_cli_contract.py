"""The exit-2 contract of issue 16: command-line numbers follow the files' rules, pictures of
huge trees are refused quickly, a closed pipe ends the command quietly, and messages name
command-line options rather than Python APIs."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from icct.cli import main
from icct.ir import ConstantLeaf, Input, Output, Policy, Split, dump
from icct.specs import parse_box, parse_number, parse_range

ROOT = Path(__file__).resolve().parents[2]
PENDULUM = str(ROOT / "examples" / "inverted_pendulum.json")
LANE = str(ROOT / "examples" / "lane_change.json")
POINT = "cart_position=0.1,pole_angle=0.05,cart_velocity=0,pole_angular_velocity=0.5"
LANE_POINT = "headway=1,left_gap=1,speed=1,driver_style=0"


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _one_error(code: int, out: str, err: str) -> None:
    assert code == 2, (code, out, err)
    assert err.count("\n") == 1 and err.startswith("icct: error: "), err
    assert out == ""


@pytest.mark.parametrize(
    "text",
    [
        "1e999",
        "-1e400",
        "١",
        "٣.٥",
        "1_0",
        " 5",
        "Infinity",
        "INF",
        "NaN",
        "0x10",
        "1e",
        "",
        "+",
        "--1",
        "1.2.3",
        "５",
    ],
)
def test_command_line_numbers_refuse_what_files_refuse(text: str) -> None:
    with pytest.raises(ValueError):
        parse_number(text, "x")


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("2", 2.0),
        ("-0.5", -0.5),
        (".5", 0.5),
        ("5.", 5.0),
        ("1e-3", 1e-3),
        ("+1E+2", 100.0),
        ("inf", math.inf),
        ("-inf", -math.inf),
        ("+inf", math.inf),
        ("1e-400", 0.0),
    ],
)
def test_command_line_numbers_read_what_files_read(text: str, value: float) -> None:
    assert parse_number(text, "x") == value


def test_nan_is_a_number_but_not_a_finite_one() -> None:
    assert math.isnan(parse_number("nan", "x"))
    with pytest.raises(ValueError, match="finite"):
        parse_number("nan", "x", finite=True)


def test_ranges_take_infinite_ends_as_unbounded_as_toml_does() -> None:
    assert parse_range("-inf:inf", "r") == (None, None)
    assert parse_range("-inf:3", "r") == (None, 3.0)
    for bad in ("inf:", ":-inf", "nan:1", "1:nan", "2:1"):
        with pytest.raises(ValueError):
            parse_range(bad, "r")


def test_box_with_infinite_ends_equals_the_property_file_domain(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from icct.ir import load

    assert parse_box(load(PENDULUM), "pole_angle=-inf:0.1") == {"pole_angle": (None, 0.1)}
    code, cli, _ = run(capsys, "bounds", PENDULUM, "--box", "pole_angle=-inf:inf", "--json")
    assert code == 0
    code, plain, _ = run(capsys, "bounds", PENDULUM, "--json")
    assert json.loads(cli) == json.loads(plain)


@pytest.mark.parametrize(
    "argv",
    [
        ["eval", PENDULUM, "--input", POINT.replace("0.05", "1e999")],
        ["eval", PENDULUM, "--input", POINT.replace("0.05", "٠.٠٥")],
        ["bounds", PENDULUM, "--box", "pole_angle=1e999:"],
        ["robustness", PENDULUM, "--point", POINT, "--allowed", "force=٠:"],
        ["switching", PENDULUM, "--top", "٣"],
        ["switching", PENDULUM, "--top", "1_0"],
        ["render", PENDULUM, "--format", "paragraph", "--precision", "١"],
        ["robustness", PENDULUM, "--point", POINT, "--allowed", "0:"],
        ["robustness", LANE, "--point", LANE_POINT, "--allowed", "x=0:"],
        ["robustness", PENDULUM, "--point", POINT, "--allowed", "force=0:", "--features", ""],
        ["train", "--env", "CartPole-v1", "--features", "2", "--l1", "0.1", "-o", "X"],
        ["train", "--env", "CartPole-v1", "--lr", "nan", "-o", "X"],
        ["train", "--env", "CartPole-v1", "--seed", "-1", "-o", "X"],
    ],
)
def test_bad_numbers_and_options_exit_2_naming_the_option(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = run(capsys, *argv)
    _one_error(code, out, err)
    for api in ("min_perturbation", "features=None", "reachable_actions"):
        assert api not in err


@pytest.mark.parametrize("n", [1, 2])
def test_counts_are_singular_or_plural(
    n: int, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    props = tmp_path / "p.toml"
    props.write_text(
        "".join(f'[[property]]\nname = "p{k}"\nguarantee = "force <= 3"\n' for k in range(n))
    )
    code, out, _ = run(capsys, "verify", PENDULUM, str(props))
    assert code == 0
    assert f"{n} {'property' if n == 1 else 'properties'} from" in out


def _chain(levels: int) -> Policy:
    nodes: list = []
    for i in range(levels):
        nodes += [Split(0, "<=", float(i), 2 * i + 1, 2 * i + 2), ConstantLeaf([float(i)])]
    nodes.append(ConstantLeaf([-1.0]))
    return Policy("deep", [Input("x", low=-1.0, high=float(levels))], [Output("y")], nodes)


@pytest.mark.parametrize("fmt", ["svg", "png"])
def test_a_picture_of_a_5000_level_tree_is_refused_quickly(
    fmt: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dump(_chain(5000), tmp_path / "deep.json")
    out = tmp_path / f"deep.{fmt}"
    start = time.perf_counter()
    code, stdout, err = run(
        capsys, "render", str(tmp_path / "deep.json"), "--format", fmt, "-o", str(out)
    )
    assert time.perf_counter() - start < 10
    _one_error(code, stdout, err)
    assert "10,001 nodes" in err and "1,023" in err and not out.exists()


def test_the_text_forms_of_a_5000_level_tree_still_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dump(_chain(5000), tmp_path / "deep.json")
    code, out, _ = run(capsys, "render", str(tmp_path / "deep.json"), "--format", "rules")
    assert code == 0 and out.count("\nrule ") == 5001


def _closed_pipe_run(*argv: str) -> subprocess.CompletedProcess[bytes]:
    """Run icct with a stdout whose reader has already gone (``icct ... | head`` after head
    exits)."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    try:
        return subprocess.run(
            [
                sys.executable,
                "-c",
                "import sys; from icct.cli import main; sys.exit(main())",
                *argv,
            ],
            stdout=write_end,
            stderr=subprocess.PIPE,
            env=env,
            timeout=120,
            check=False,
        )
    finally:
        os.close(write_end)


@pytest.mark.parametrize(
    "argv",
    [
        ["info", PENDULUM],
        ["info", PENDULUM, "--json"],
        ["render", PENDULUM, "--format", "png"],
        ["verify", PENDULUM, str(ROOT / "examples" / "inverted_pendulum.props.toml")],
    ],
)
def test_a_closed_pipe_ends_quietly(argv: list[str]) -> None:
    done = _closed_pipe_run(*argv)
    assert done.stderr == b"" and done.returncode == 141


def test_a_long_expression_is_quoted_around_the_error_only(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    props = tmp_path / "p.toml"
    props.write_text('[[property]]\nname = "p"\nguarantee = "' + "force + " * 1000 + 'nope <= 3"\n')
    code, out, err = run(capsys, "verify", PENDULUM, str(props))
    _one_error(code, out, err)
    assert "unknown name 'nope'" in err and len(err) < 600
    assert err.rstrip().endswith("force + nope <= 3'") and "of '..." in err


def test_switching_on_a_domain_up_to_the_largest_double_prints_no_warning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = json.loads(Path(PENDULUM).read_text())
    doc["inputs"][0]["high"] = 1.7976931348623157e308
    (tmp_path / "p.json").write_text(json.dumps(doc))
    code, out, err = run(capsys, "switching", str(tmp_path / "p.json"), "--top", "1")
    assert code == 0 and err == "" and "1.7976931348623157e308" in out


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="needs /dev/zero")
@pytest.mark.parametrize(
    "argv",
    [
        ["info", "/dev/zero"],
        ["verify", PENDULUM, "/dev/zero"],
        ["eval", PENDULUM, "--csv", "/dev/zero"],
    ],
)
def test_an_endless_input_file_is_refused_at_a_size_limit(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = run(capsys, *argv)
    _one_error(code, out, err)
    assert "more than 256 MiB" in err


@pytest.mark.parametrize("fmt", ["svg", "png"])
def test_a_picture_is_not_renamed_over_a_special_file(
    fmt: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import stat

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    code, out, err = run(capsys, "render", PENDULUM, "--format", fmt, "-o", str(fifo))
    _one_error(code, out, err)
    assert "not a regular file" in err and stat.S_ISFIFO(fifo.stat().st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe"]


def test_a_graphviz_failure_is_one_line_without_error_twice(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import graphviz

    def fail(*_: object, **__: object) -> bytes:
        raise graphviz.CalledProcessError(
            1, ["dot"], stderr=b"Warning: big\nError: trouble in init_rank\n"
        )

    monkeypatch.setattr(graphviz.Source, "pipe", fail)
    code, out, err = run(
        capsys, "render", PENDULUM, "--format", "svg", "-o", str(tmp_path / "p.svg")
    )
    _one_error(code, out, err)
    assert err == "icct: error: Graphviz's dot failed: trouble in init_rank\n"
