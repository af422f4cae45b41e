"""The icct command: documented JSON forms, results equal to the Python API, clean errors."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from icct.cli import main
from icct.ir import evaluate, in_domain, leaf_index, load, path, prune, simplify, specialize, stats

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
PENDULUM = str(EXAMPLES / "inverted_pendulum.json")
LANE = str(EXAMPLES / "lane_change.json")
POINT = "cart_position=0.1,pole_angle=0.05,cart_velocity=0,pole_angular_velocity=0.5"


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_info_json_has_the_documented_keys(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "info", PENDULUM, "--json")
    doc = json.loads(out)
    p, s = load(PENDULUM), stats(load(PENDULUM))
    assert code == 0
    assert {k: doc[k] for k in ("depth", "leaves", "splits")} == {
        "depth": s.depth,
        "leaves": s.leaves,
        "splits": s.splits,
    }
    assert doc["inputs"] == list(p.input_names) and doc["outputs"] == ["force"]
    assert doc["actions"] is None and doc["features_used"] == list(s.features_used)
    lane = json.loads(run(capsys, "info", LANE, "--json")[1])
    assert lane["actions"] == ["keep_lane", "change_left", "slow_down"] and lane["outputs"] == []


def test_info_text_names_inputs_and_transform(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "info", PENDULUM)
    assert code == 0 and "pole_angle [rad]: -0.2 .. 0.2" in out and "tanh_affine [-3, 3]" in out


def test_eval_json_equals_the_evaluator(capsys: pytest.CaptureFixture[str]) -> None:
    p = load(PENDULUM)
    x = [0.1, 0.05, 0.0, 0.5]
    code, out, _ = run(capsys, "eval", PENDULUM, "--input", POINT, "--json")
    doc = json.loads(out)
    assert code == 0
    assert doc["outputs"]["force"] == float(evaluate(p, x)[0])
    assert doc["leaf"] == leaf_index(p, x) and doc["in_domain"] is True
    assert doc["path"] == path(p, x)
    code, out, _ = run(capsys, "eval", PENDULUM, "--input", POINT)
    lines = out.splitlines()
    assert lines[0] == "node 0: pole_angle = 0.05 <= 0.013 is false -> node 4"
    assert lines[-1] == f"force = {float(evaluate(p, x)[0])!r} N"
    lane = load(LANE)
    code, out, _ = run(
        capsys,
        "eval",
        LANE,
        "--input",
        "headway=10,left_gap=30,speed=20,driver_style=0.5",
        "--json",
    )
    doc = json.loads(out)
    assert doc["action"] == lane.actions[evaluate(lane, [10, 30, 20, 0.5])]


def test_eval_out_of_domain_and_nan(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(
        capsys,
        "eval",
        PENDULUM,
        "--input",
        "cart_position=5,pole_angle=nan,cart_velocity=0,pole_angular_velocity=0",
        "--json",
    )
    doc = json.loads(out)
    assert code == 0 and doc["in_domain"] is False
    assert doc["leaf"] == leaf_index(load(PENDULUM), [5.0, np.nan, 0.0, 0.0])
    code, out, _ = run(capsys, "eval", PENDULUM, "--input", POINT.replace("0.05", "0.5"))
    assert code == 0 and "outside the declared domain" in out


def test_prune_writes_an_equivalent_policy(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "pruned.json"
    code, out, _ = run(
        capsys, "prune", PENDULUM, "--domain", "pole_angle=0.02:", "-o", str(target), "--json"
    )
    summary = json.loads(out)
    got = load(target)
    assert code == 0
    assert got == prune(load(PENDULUM), {"pole_angle": (0.02, None)})
    assert summary["nodes_after"] == len(got.nodes) < summary["nodes_before"]


def test_prune_to_stdout(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "prune", PENDULUM)
    assert code == 0 and json.loads(out)["format"] == "icct.tree"


def test_specialize_equals_evaluating_with_the_fixed_value(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "person.json"
    code, _, _ = run(
        capsys, "specialize", LANE, "--fix", "driver_style=0.5", "--prune", "-o", str(target)
    )
    got, lane = load(target), load(LANE)
    assert code == 0 and got.input_names == ("headway", "left_gap", "speed")
    X = np.random.default_rng(0).uniform([0, 0, 0], [100, 100, 40], (500, 3))
    full = np.hstack([X, np.full((500, 1), 0.5)])
    np.testing.assert_array_equal(evaluate(got, X), evaluate(lane, full))


BAD = [
    ("missing file", ["info", "/nonexistent/p.json"], "cannot read policy file"),
    ("not json", ["info", "{PYPROJECT}"], "invalid JSON"),
    ("unknown input", ["eval", PENDULUM, "--input", "speed=1"], "unknown input 'speed'"),
    ("missing input", ["eval", PENDULUM, "--input", "pole_angle=0"], "missing values"),
    ("not a number", ["eval", PENDULUM, "--input", POINT.replace("0.05", "abc")], "not a number"),
    ("bad pair", ["eval", PENDULUM, "--input", "pole_angle"], "name=value"),
    ("twice", ["eval", PENDULUM, "--input", POINT + ",pole_angle=1"], "given twice"),
    ("bad box", ["prune", PENDULUM, "--domain", "pole_angle=1"], "lo:hi"),
    ("reversed box", ["prune", PENDULUM, "--domain", "pole_angle=0.1:0"], "low"),
    ("disjoint box", ["prune", PENDULUM, "--domain", "pole_angle=1:2"], "does not meet"),
    ("inf fix", ["specialize", PENDULUM, "--fix", "pole_angle=inf"], "finite"),
    ("fix outside", ["specialize", PENDULUM, "--fix", "pole_angle=3"], "outside"),
    ("no command", [], "required"),
    ("unknown command", ["frobnicate"], "invalid choice"),
    ("unknown flag", ["info", PENDULUM, "--nope"], "unrecognized"),
    ("json needs -o", ["prune", PENDULUM, "--json"], "-o FILE"),
]


@pytest.mark.parametrize(("argv", "fragment"), [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_input_gives_one_line_and_status_2(
    argv: list[str], fragment: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pyproject = str(Path(__file__).resolve().parents[2] / "pyproject.toml")
    argv = [a.replace("{PYPROJECT}", pyproject) for a in argv]
    target = tmp_path / "out.json"
    if argv and argv[0] in ("prune", "specialize") and "-o" not in argv and "--json" not in argv:
        argv += ["-o", str(target)]
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("icct: error: ") and fragment in err, err
    assert "Traceback" not in err and out == ""
    assert not target.exists()


def test_invalid_policy_file_error_names_file_and_json_path(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = json.loads(Path(PENDULUM).read_text())
    doc["nodes"][1]["split"]["feature"] = 9
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    code, _, err = run(capsys, "info", str(bad))
    assert code == 2 and str(bad) in err and "$.nodes[1].split.feature" in err


def test_failed_write_leaves_no_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "missing_dir" / "out.json"
    code, _, err = run(capsys, "prune", PENDULUM, "-o", str(target))
    assert code == 2 and err.startswith("icct: error: cannot write")
    assert not target.parent.exists()


def test_existing_output_is_untouched_on_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "out.json"
    target.write_text("keep me")
    code, _, _ = run(capsys, "specialize", PENDULUM, "--fix", "nope=1", "-o", str(target))
    assert code == 2 and target.read_text() == "keep me"
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_console_script_runs_without_traceback() -> None:
    exe = shutil.which("icct", path=str(Path(sys.executable).parent))
    assert exe is not None, "the icct console script is installed with the project"
    ok = subprocess.run([exe, "info", PENDULUM, "--json"], capture_output=True, text=True)
    assert ok.returncode == 0 and json.loads(ok.stdout)["leaves"] == 4
    bad = subprocess.run([exe, "eval", PENDULUM, "--input", "x=1"], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.startswith("icct: error:")
    assert "Traceback" not in bad.stderr
    debug = subprocess.run(
        [exe, "--debug", "eval", PENDULUM, "--input", "x=1"], capture_output=True, text=True
    )
    assert debug.returncode != 0 and "Traceback" in debug.stderr


def test_eval_csv_equals_the_evaluator(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = load(PENDULUM)
    rng = np.random.default_rng(1)
    X = rng.uniform(-0.3, 0.3, (50, 4))
    X[0, 1] = np.nan
    order = [2, 0, 3, 1]  # columns in another order than the policy's inputs
    lines = [",".join(p.input_names[i] for i in order)]
    lines += [",".join(repr(float(row[i])) for i in order) for row in X]
    src = tmp_path / "in.csv"
    src.write_text("\n".join(lines) + "\n")
    target = tmp_path / "out.csv"
    code, _, _ = run(capsys, "eval", PENDULUM, "--csv", str(src), "-o", str(target))
    rows = [r.split(",") for r in target.read_text().splitlines()]
    assert code == 0
    assert rows[0] == [*p.input_names, "force", "leaf", "in_domain"]
    got = np.array([[float(c) for c in r[:5]] for r in rows[1:]])
    np.testing.assert_array_equal(got[:, :4], X)
    np.testing.assert_array_equal(got[:, 4], evaluate(p, X)[:, 0])
    assert [int(r[5]) for r in rows[1:]] == list(leaf_index(p, X))
    assert rows[1][6] == "false"


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        ("", "empty file"),
        ("cart_position,pole_angle\n0,0\n", "missing columns"),
        ("cart_position,pole_angle,cart_velocity,pole_angular_velocity,pole_angle\n", "twice"),
        ("cart_position,pole_angle,cart_velocity,pole_angular_velocity,t\n", "unknown input"),
        ("cart_position,pole_angle,cart_velocity,pole_angular_velocity\n0,0,x,0\n", "line 2"),
        ("cart_position,pole_angle,cart_velocity,pole_angular_velocity\n0,0,0\n", "3 cells"),
    ],
)
def test_eval_csv_errors(
    content: str, fragment: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "in.csv"
    src.write_text(content)
    target = tmp_path / "out.csv"
    code, _, err = run(capsys, "eval", PENDULUM, "--csv", str(src), "-o", str(target))
    assert code == 2 and fragment in err and err.count("\n") == 1 and not target.exists()


def test_eval_needs_exactly_one_source(capsys: pytest.CaptureFixture[str]) -> None:
    assert run(capsys, "eval", PENDULUM)[0] == 2
    assert run(capsys, "eval", PENDULUM, "--input", POINT, "--csv", "x.csv")[0] == 2


def test_eval_csv_skips_bom_and_blank_lines_and_counts_real_lines(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "in.csv"
    names = "cart_position,pole_angle,cart_velocity,pole_angular_velocity"
    src.write_text("\ufeff" + names + "\n\n0,0,0,0\n\n", encoding="utf-8")
    code, out, _ = run(capsys, "eval", PENDULUM, "--csv", str(src))
    assert code == 0 and len(out.splitlines()) == 2
    src.write_text(names + "\n\n0,0,0,0\n\n0,x,0,0\n")
    code, _, err = run(capsys, "eval", PENDULUM, "--csv", str(src))
    assert code == 2 and "line 5" in err


def test_debug_anywhere_shows_the_traceback_and_keeps_status_2(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, _, err = run(capsys, "info", "/nonexistent.json", "--debug")
    assert (
        code == 2
        and "Traceback" in err
        and err.rstrip().endswith(
            "icct: error: cannot read policy file '/nonexistent.json': No such file or directory"
        )
    )


def test_a_bug_is_reported_in_one_line_with_its_own_status(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import icct.cli
    import icct.cli.ir_commands

    def broken(_: object) -> object:
        raise RuntimeError("boom")

    monkeypatch.setattr(icct.cli.ir_commands, "stats", broken)
    code, _, err = run(capsys, "info", PENDULUM)
    assert code == icct.cli.common.EXIT_INTERNAL and err.count("\n") == 1
    assert "internal error" in err and "RuntimeError: boom" in err


def test_errors_stay_on_one_line_whatever_the_names(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from icct.ir import ConstantLeaf, Input, Output, Policy, dump

    p = Policy(
        "p",
        [Input("a\u2028b"), Input("c\x0bd"), Input("e\nf")],
        [Output("y")],
        [ConstantLeaf([0.0])],
    )
    dump(p, tmp_path / "p.json")
    code, _, err = run(capsys, "eval", str(tmp_path / "p.json"), "--input", "z=1")
    assert code == 2 and len(err.splitlines()) == 1 and "\\u2028" in err


def test_policy_without_inputs_evaluates_with_an_empty_spec(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from icct.ir import ConstantLeaf, Output, Policy, dump

    dump(Policy("c", [], [Output("y")], [ConstantLeaf([4.0])]), tmp_path / "c.json")
    code, out, _ = run(capsys, "eval", str(tmp_path / "c.json"), "--input", "", "--json")
    assert code == 0 and json.loads(out)["outputs"] == {"y": 4.0}


def test_output_files_keep_mode_follow_symlinks_and_name_the_given_path(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "out.json"
    target.write_text("old")
    target.chmod(0o644)
    assert run(capsys, "prune", PENDULUM, "-o", str(target))[0] == 0
    assert target.stat().st_mode & 0o777 == 0o644 and load(target).name == "inverted_pendulum"
    real = tmp_path / "real.json"
    real.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(real)
    assert run(capsys, "prune", PENDULUM, "-o", str(link))[0] == 0
    assert link.is_symlink() and load(real).name == "inverted_pendulum"
    for bad, says in (
        (str(tmp_path), f"cannot write {str(tmp_path)!r}: is a directory"),
        ("", "cannot write: empty output path"),
    ):
        code, _, err = run(capsys, "prune", PENDULUM, "-o", bad)
        assert code == 2 and says in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.json", "out.json", "real.json"]


@pytest.mark.parametrize(
    "argv",
    [
        ["eval", PENDULUM, "--input", POINT, "-o", "x.csv"],
        ["eval", PENDULUM, "--input", POINT.replace("0.05", "5_0")],
    ],
)
def test_more_bad_arguments(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, *argv)
    assert code == 2 and err.startswith("icct: error:")


def test_specialize_prune_and_prune_simplify_do_what_they_say(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    lane = load(LANE)
    plain, pruned = tmp_path / "plain.json", tmp_path / "pruned.json"
    run(capsys, "specialize", LANE, "--fix", "driver_style=0.5", "-o", str(plain))
    code, out, _ = run(
        capsys,
        "specialize",
        LANE,
        "--fix",
        "driver_style=0.5",
        "--prune",
        "-o",
        str(pruned),
        "--json",
    )
    assert code == 0 and json.loads(out)["inputs_after"] == ["headway", "left_gap", "speed"]
    assert load(plain) == specialize(lane, {"driver_style": 0.5})
    assert load(pruned) == simplify(prune(load(plain)))
    assert len(load(pruned).nodes) < len(load(plain).nodes)
    from icct.ir import ConstantLeaf, Input, Output, Policy, Split, dump

    twins = Policy(
        "t",
        [Input("x", low=0.0, high=1.0), Input("w")],
        [Output("y")],
        [
            Split(1, "<=", 0.0, 1, 2),
            ConstantLeaf([1.0]),
            Split(0, "<=", 5.0, 3, 4),
            ConstantLeaf([1.0]),
            ConstantLeaf([2.0]),
        ],
    )
    dump(twins, tmp_path / "twins.json")
    target = tmp_path / "ps.json"
    for extra, nodes in (([], 3), (["--simplify"], 1)):
        run(capsys, "prune", str(tmp_path / "twins.json"), *extra, "-o", str(target))
        assert len(load(target).nodes) == nodes
    assert load(target) == simplify(prune(twins))


def test_info_text_of_a_discrete_policy(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "info", LANE)
    assert code == 0 and "actions: keep_lane, change_left, slow_down" in out
    assert "driver_style: -1 .. 1 role=embedding" in out


def test_spec_syntax_details(capsys: pytest.CaptureFixture[str]) -> None:
    spaced = " cart_position = 0.1 , pole_angle=0.05,cart_velocity=0,pole_angular_velocity=0.5"
    code, out, _ = run(capsys, "eval", PENDULUM, "--input", spaced, "--json")
    assert code == 0 and json.loads(out)["leaf"] == 6
    code, _, err = run(capsys, "eval", PENDULUM, "--input", POINT.replace(",", ",,", 1))
    assert code == 2 and "empty entry" in err


def test_eval_csv_flags_and_discrete_actions(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    lane = load(LANE)
    rng = np.random.default_rng(2)
    X = rng.uniform([-10, 0, 0, -1.5], [110, 100, 40, 1.5], (80, 4))
    src = tmp_path / "in.csv"
    src.write_text(
        ",".join(lane.input_names)
        + "\n"
        + "\n".join(",".join(repr(float(v)) for v in row) for row in X)
        + "\n"
    )
    code, out, _ = run(capsys, "eval", LANE, "--csv", str(src))
    rows = [r.split(",") for r in out.splitlines()[1:]]
    assert code == 0
    assert [r[4] for r in rows] == [lane.actions[a] for a in evaluate(lane, X)]
    assert [r[6] == "true" for r in rows] == list(in_domain(lane, X))
    assert 0 < sum(r[6] == "true" for r in rows) < len(rows)


def test_eval_csv_refuses_ambiguous_result_columns(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from icct.ir import ConstantLeaf, Input, Output, Policy, dump

    dump(Policy("p", [Input("leaf")], [Output("y")], [ConstantLeaf([0.0])]), tmp_path / "p.json")
    (tmp_path / "in.csv").write_text("leaf\n1\n")
    code, _, err = run(capsys, "eval", str(tmp_path / "p.json"), "--csv", str(tmp_path / "in.csv"))
    assert code == 2 and "result columns" in err


def test_output_to_a_fifo_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import os

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    code, _, err = run(capsys, "prune", PENDULUM, "-o", str(fifo))
    assert code == 2 and "not a regular file" in err and not fifo.is_file()


def test_new_output_files_get_the_umask_mode(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import os

    old = os.umask(0o027)
    try:
        assert run(capsys, "prune", PENDULUM, "-o", str(tmp_path / "new.json"))[0] == 0
    finally:
        os.umask(old)
    assert (tmp_path / "new.json").stat().st_mode & 0o777 == 0o640
