"""``icct demo``: the whole pipeline on a tiny training budget (the plumbing, not the return)."""

from __future__ import annotations

import io
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from icct.cli import main
from icct.demo import DemoConfig, probes, run_demo
from icct.ir import Split, load


def test_demo_pipeline_writes_everything_and_generated_code_matches(tmp_path: Path) -> None:
    out = io.StringIO()
    summary = run_demo(tmp_path / "demo", DemoConfig(steps=300, probes=400), out=out, progress=None)
    root = tmp_path / "demo"
    for name in (
        "run/model.zip",
        "run/policy.json",
        "run/learning_curve.png",
        "policy.txt",
        "c/controller.c",
        "c/controller.h",
        "python/controller.py",
        "summary.json",
    ):
        assert (root / name).is_file(), name
    assert json.loads((root / "summary.json").read_text()) == summary
    # the demo trains with its smaller critic (recipe.DEMO_CRITIC), as run/config.json says
    assert json.loads((root / "run" / "config.json").read_text())["critic"] == [64, 64]
    policy = load(root / "run" / "policy.json")
    splits = sum(isinstance(n, Split) for n in policy.nodes)
    assert summary["probes"] == 400 + 3 * splits
    assert summary["python_identical"] == summary["probes"]
    if shutil.which("cc") or shutil.which("gcc"):
        assert summary["c_identical"] == summary["probes"]
    assert len(summary["return_torch"]) == len(summary["return_ir"]) == 5
    assert set(summary["properties"].values()) <= {"proved", "violated", "unknown"}
    assert summary["properties"]["force within actuator limits"] == "proved"
    lo, hi = summary["bounds"]["force"]
    assert -3.0 <= lo <= hi <= 3.0
    text = out.getvalue()
    assert "[6/6] summary" in text and "bit-identical" in text


def test_probes_hit_every_threshold_and_its_neighbours(tmp_path: Path) -> None:
    policy = load(Path(__file__).resolve().parents[2] / "examples" / "inverted_pendulum.json")
    X = probes(policy, 50, seed=1)
    for node in policy.nodes:
        if isinstance(node, Split):
            t = node.threshold
            column = X[:, node.feature]
            for v in (math.nextafter(t, -math.inf), t, math.nextafter(t, math.inf)):
                assert np.any(column == v)
    inside = [(X[:50, i] >= f.low) & (X[:50, i] <= f.high) for i, f in enumerate(policy.inputs)]
    assert np.all(inside)


def test_a_bad_property_file_fails_before_training(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    props = tmp_path / "bad.toml"
    props.write_text('[[property]]\nname = "p"\nguarantee = "thrust <= 1"\n')
    code = main(
        [
            "demo",
            "--steps",
            "100",
            "--properties",
            str(props),
            "-o",
            str(tmp_path / "out"),
            "--quiet",
        ]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("icct: error:") and "thrust" in err and err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_another_env_is_checked_against_its_action_box(tmp_path: Path) -> None:
    summary = run_demo(
        tmp_path / "lander",
        DemoConfig(env_id="icct/LunarLanderContinuous-v3", steps=200, probes=100),
        out=io.StringIO(),
        progress=None,
    )
    assert summary["properties"] == {
        "main_engine within its action box": "proved",
        "lateral_engine within its action box": "proved",
    }
    assert set(summary["bounds"]) == {"main_engine", "lateral_engine"}


@pytest.mark.parametrize(
    "argv",
    [
        ["--env", "NoSuch-v0"],
        ["--env", "CartPole-v1"],
        ["--features", "99"],
        ["--leaves", "3"],
    ],
)
def test_bad_settings_fail_before_training(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["demo", *argv, "--steps", "100", "-o", str(tmp_path / "out"), "--quiet"]) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith("icct: error:") and captured.err.count("\n") == 1
    assert "training" not in captured.out
    assert not (tmp_path / "out").exists()


def test_an_output_path_that_is_a_file_fails_before_training(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "afile"
    target.write_text("keep")
    assert main(["demo", "--steps", "100", "-o", str(target), "--quiet"]) == 2
    captured = capsys.readouterr()
    assert "not a directory" in captured.err and "training" not in captured.out
    assert target.read_text() == "keep"


def test_demo_compares_bits_not_values() -> None:
    """The demo's "bit for bit" check: 0.0 and -0.0 differ, NaN matches NaN."""
    from icct.demo import _same

    a = np.array([[0.0, 1.0], [np.nan, 2.0], [1.0, 1.0]])
    b = np.array([[-0.0, 1.0], [np.nan, 2.0], [1.0, np.nextafter(1.0, 2.0)]])
    assert _same(a, b).tolist() == [False, True, False]
    assert _same(a, a).all()
