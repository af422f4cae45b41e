"""``icct render`` and ``icct codegen``: files equal to the Python API, clean errors."""

from __future__ import annotations

import importlib.util
import subprocess
from pathlib import Path

import pytest

from export import generate_c, generate_python, to_dot, to_text
from icct.cli import main
from icct.ir import evaluate, load
from tests.cli.test_cli import LANE, PENDULUM, POINT, run
from tests.export.test_export_render import needs_dot
from tests.support.export_helpers import GCC, needs_gcc


def test_render_text_formats_equal_the_api(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    policy = load(PENDULUM)
    for fmt, style in (("paragraph",) * 2, ("rules",) * 2, ("markdown",) * 2):
        code, out, err = run(capsys, "render", PENDULUM, "--format", fmt)
        assert (code, err) == (0, "") and out == to_text(policy, style)
    code, out, _ = run(capsys, "render", PENDULUM, "--format", "paragraph", "--precision", "exact")
    assert out == to_text(policy, precision=None)
    target = tmp_path / "p.dot"
    code, out, _ = run(
        capsys, "render", PENDULUM, "--format", "dot", "--highlight", POINT, "-o", str(target)
    )
    assert code == 0 and out == ""
    assert target.read_text() == to_dot(policy, highlight=[0.1, 0.05, 0.0, 0.5])


@needs_dot
def test_render_pictures_to_files(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    for fmt, magic in (("svg", b"<?xml"), ("png", b"\x89PNG")):
        target = tmp_path / f"p.{fmt}"
        code, _, err = run(capsys, "render", LANE, "--format", fmt, "-o", str(target))
        assert (code, err) == (0, "") and target.read_bytes().startswith(magic)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["render", PENDULUM, "--format", "gif"], "invalid choice"),
        (["render", PENDULUM, "--format", "paragraph", "--precision", "0"], "--precision"),
        (["render", PENDULUM, "--format", "paragraph", "--precision", "many"], "--precision"),
        (["render", PENDULUM, "--format", "paragraph", "--highlight", POINT], "--highlight"),
        (["render", PENDULUM, "--format", "dot", "--highlight", "pole_angle=1"], "missing"),
        (["render", PENDULUM, "--format", "dot", "--highlight", "nope=1"], "unknown input"),
        (["render", "/nonexistent.json", "--format", "dot"], "nonexistent"),
        (["codegen", PENDULUM, "--lang", "c", "--prefix", "int", "-o", "OUT"], "reserved"),
        (["codegen", PENDULUM, "--lang", "c", "--prefix", "a b", "-o", "OUT"], "identifier"),
        (["codegen", PENDULUM, "--lang", "python", "--dtype", "float", "-o", "OUT"], "--dtype"),
        (["codegen", PENDULUM, "--lang", "java", "-o", "OUT"], "invalid choice"),
        (["codegen", PENDULUM, "--lang", "c"], "-o"),
    ],
)
def test_bad_arguments_give_status_2_and_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, argv: list[str], message: str
) -> None:
    argv = [str(tmp_path / "out") if a == "OUT" else a for a in argv]
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert err.startswith("icct: error: ") and err.count("\n") == 1 and message in err
    assert not (tmp_path / "out").exists()


def test_codegen_writes_the_api_files(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    policy = load(PENDULUM)
    out_dir = tmp_path / "gen" / "c"
    code, out, _ = run(
        capsys,
        "codegen",
        PENDULUM,
        "--lang",
        "c",
        "--prefix",
        "pend",
        "--dtype",
        "float",
        "--mode",
        "table",
        "-o",
        str(out_dir),
    )
    assert code == 0 and "pend.h" in out
    for name, text in generate_c(policy, prefix="pend", dtype="float", mode="table").items():
        assert (out_dir / name).read_text() == text
    code, _, _ = run(capsys, "codegen", PENDULUM, "--lang", "python", "-o", str(tmp_path))
    assert code == 0
    assert (tmp_path / "policy.py").read_text() == generate_python(policy)["policy.py"]
    spec = importlib.util.spec_from_file_location("cli_generated_policy", tmp_path / "policy.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    status, outputs = mod.evaluate([0.1, 0.05, 0.0, 0.5])
    assert status == 0 and outputs == evaluate(policy, [0.1, 0.05, 0.0, 0.5]).tolist()
    (tmp_path / "file").write_text("x")
    assert main(["codegen", PENDULUM, "--lang", "c", "-o", str(tmp_path / "file")]) == 2


@needs_gcc
def test_codegen_c_compiles_and_runs_from_the_cli(tmp_path: Path) -> None:
    assert main(["codegen", LANE, "--lang", "c", "--prefix", "lane", "-o", str(tmp_path)]) == 0
    (tmp_path / "main.c").write_text(
        '#include <stdio.h>\n#include "lane.h"\nint main(void)\n{\n'
        "    const double in[LANE_N_IN] = {12.0, 30.0, 20.0, 0.5};\n    int action = -1;\n"
        "    int status = lane_eval(in, &action);\n"
        '    printf("%d %s %d\\n", status, lane_action_name(action), lane_leaf(in));\n'
        "    return 0;\n}\n"
    )
    exe = tmp_path / "lane"
    subprocess.run(
        [
            GCC or "gcc",
            "-std=c99",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
            "-O2",
            "-o",
            str(exe),
            str(tmp_path / "main.c"),
            str(tmp_path / "lane.c"),
            "-lm",
        ],
        check=True,
    )
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    assert out == "0 change_left 5\n"


def test_codegen_no_domain_check_is_the_api_option(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    policy = load(PENDULUM)
    code, _, _ = run(
        capsys, "codegen", PENDULUM, "--lang", "c", "--no-domain-check", "-o", str(tmp_path / "c")
    )
    assert code == 0
    for name, text in generate_c(policy, domain_check=False).items():
        assert (tmp_path / "c" / name).read_text() == text
    code, _, _ = run(
        capsys,
        "codegen",
        PENDULUM,
        "--lang",
        "python",
        "--no-domain-check",
        "-o",
        str(tmp_path / "py"),
    )
    assert code == 0
    assert (tmp_path / "py" / "policy.py").read_text() == generate_python(
        policy, domain_check=False
    )["policy.py"]
