"""``icct pnt`` train / evaluate / specialize, and ``icct specialize`` on the exported tree."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from icct.cli import main
from icct.ir import evaluate, load


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("pnt") / "run"
    assert (
        main(
            [
                "pnt",
                "train",
                "--dataset",
                "lowdim",
                "--seed",
                "2",
                "--quick",
                "--quiet",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    return out


def test_train_writes_the_policy_and_the_metrics(run_dir: Path) -> None:
    metrics = json.loads((run_dir / "metrics.json").read_text())
    for key in ("accuracy", "accuracy_discretized", "accuracy_ir", "accuracy_online"):
        assert 0.0 <= metrics[key] <= 1.0
    assert set(metrics["baselines"]) == {"cart", "mlp", "kmeans_mlp", "ddt"}
    assert "held-out" in metrics["protocol"] and metrics["heldout_people"] == 20
    policy = load(run_dir / "policy.json")
    assert [i.role for i in policy.inputs] == ["state", "state", "embedding", "embedding"]
    assert policy.actions == ("y0", "y1")


def test_evaluate_reproduces_the_recorded_metrics(
    run_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    capsys.readouterr()
    assert main(["pnt", "evaluate", str(run_dir), "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    recorded = json.loads((run_dir / "metrics.json").read_text())
    for key in ("accuracy", "accuracy_discretized", "accuracy_ir", "accuracy_online"):
        assert again[key] == recorded[key]


def test_person_trees_from_pnt_and_generic_specialize_agree(run_dir: Path, tmp_path: Path) -> None:
    table = json.loads((run_dir / "embeddings.json").read_text())
    omega = table["heldout"][3]
    assert (
        main(
            [
                "pnt",
                "specialize",
                str(run_dir),
                "--person",
                "heldout:3",
                "-o",
                str(tmp_path / "a.json"),
            ]
        )
        == 0
    )
    fix = ",".join(f"omega{j}={v!r}" for j, v in enumerate(omega))
    assert (
        main(
            [
                "specialize",
                str(run_dir / "policy.json"),
                "--fix",
                fix,
                "-o",
                str(tmp_path / "b.json"),
            ]
        )
        == 0
    )
    full, a, b = (
        load(p) for p in (run_dir / "policy.json", tmp_path / "a.json", tmp_path / "b.json")
    )
    states = np.random.default_rng(0).normal(size=(500, 2))
    states[:, 1] = states[:, 1] > 0
    want = np.asarray(evaluate(full, np.concatenate([states, np.tile(omega, (500, 1))], 1)))
    assert np.array_equal(np.asarray(evaluate(a, states)), want)
    assert np.array_equal(np.asarray(evaluate(b, states)), want)


@pytest.mark.parametrize(
    "argv",
    [
        ["pnt", "train", "--dataset", "nope", "-o", "X"],
        ["pnt", "train", "--dataset", "lowdim", "--epochs", "0", "-o", "X"],
        ["pnt", "evaluate", "/nonexistent/run"],
        ["pnt", "specialize", "/nonexistent/run", "--person", "train:0"],
    ],
)
def test_bad_input_is_one_line_and_status_2(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [str(tmp_path / a) if a == "X" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("icct: error: ") and err.count("\n") == 1


@pytest.mark.parametrize("person", ["heldout:999", "someone", "train:x", "heldout:²"])
def test_bad_person_is_a_usage_error(
    run_dir: Path, person: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["pnt", "specialize", str(run_dir), "--person", person]) == 2
    assert capsys.readouterr().err.startswith("icct: error: ")


@pytest.mark.parametrize(
    "damage",
    [
        ("embeddings.json", '{"train": []}'),
        ("embeddings.json", "[1, 2]"),
        ("embeddings.json", "{not json"),
    ],
)
def test_a_damaged_run_directory_is_a_usage_error(
    run_dir: Path, tmp_path: Path, damage: tuple[str, str], capsys: pytest.CaptureFixture[str]
) -> None:
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy)
    name, text = damage
    (copy / name).write_text(text)
    assert main(["pnt", "specialize", str(copy), "--person", "heldout:0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("icct: error: ") and err.count("\n") == 1


def test_a_model_file_of_something_else_is_a_usage_error(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy)
    torch.save({"weights": torch.zeros(3)}, copy / "model.pt")
    assert main(["pnt", "evaluate", str(copy)]) == 2
    err = capsys.readouterr().err
    assert "is not a PNT run's model" in err and err.count("\n") == 1


def test_a_run_directory_holds_no_staging_leftovers(run_dir: Path) -> None:
    assert sorted(p.name for p in run_dir.iterdir()) == sorted(
        ["model.pt", "policy.json", "embeddings.json", "metrics.json"]
    )
