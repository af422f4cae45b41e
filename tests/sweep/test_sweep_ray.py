"""icct sweep on a local Ray (2 CPUs, one session for the module): tiny SAC trials, rows of
results.csv equal to each run directory's own files, a failing trial recorded without
stopping the sweep, and --resume running only what did not finish."""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("ray")

from icct.cli import main

TINY = """
env = "icct/InvertedPendulum-v5"
steps = 200
learning_starts = 150
eval_every = 200
validation_episodes = 1
eval_episodes = 1
batch_size = 32
critic = [16]
gradient_steps = 1
leaves = [2]
seeds = [0, 1]
features = [1]

[[grid]]

[[grid]]  # more features than the pendulum observes: only the learner finds out
features = [9]
seeds = [0]
"""


@pytest.fixture(scope="module")
def ray_session() -> Iterator[None]:
    import ray

    from icct.sweep.runner import import_ray

    import_ray()  # Ray's quiet settings, as icct sweep uses them
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def first_sweep(ray_session: None, tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.mktemp("sweep")
    (base / "sweep.toml").write_text(TINY)
    code = main(["sweep", str(base / "sweep.toml"), "-o", str(base / "out")])
    assert code == 1  # one trial failed
    return base


def _rows(out: Path) -> list[dict[str, str]]:
    with open(out / "results.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def _count_parameters(policy: dict) -> int:
    """Chapter 7.7.1's count of a crisp tree read straight from the IR JSON."""
    n = 0
    for node in policy["nodes"]:
        if "split" in node:
            n += 2
        else:
            n += sum(1 + 2 * len(out["terms"]) for out in node["leaf"]["outputs"])
    return n


def test_each_row_is_its_own_run_directory(first_sweep: Path) -> None:
    out = first_sweep / "out"
    rows = _rows(out)
    assert list(rows[0]) == [
        "env",
        "algo",
        "leaves",
        "features",
        "seed",
        "steps",
        "return_ir",
        "return_torch",
        "active_parameters",
        "seconds",
        "run_dir",
        "status",
        "error",
    ]
    ok = [r for r in rows if r["status"] == "ok"]
    assert sorted(r["seed"] for r in ok) == ["0", "1"]
    for row in ok:
        run = Path(row["run_dir"])
        assert run.parent == out / "runs"
        assert {p.name for p in run.iterdir()} == {
            "config.json",
            "evaluations.json",
            "learning_curve.png",
            "model.zip",
            "policy.json",
        }
        evaluations = json.loads((run / "evaluations.json").read_text())
        config = json.loads((run / "config.json").read_text())
        final = evaluations["final"]
        assert float(row["return_ir"]) == pytest.approx(
            sum(final["ir"]) / len(final["ir"]), rel=1e-12, abs=1e-12
        )
        assert float(row["return_torch"]) == pytest.approx(
            sum(final["torch"]) / len(final["torch"]), rel=1e-12, abs=1e-12
        )
        assert int(row["steps"]) == evaluations["steps_trained"] == config["steps"] == 200
        assert (
            row["env"],
            row["algo"],
            int(row["leaves"]),
            int(row["features"]),
            int(row["seed"]),
        ) == (
            config["env_id"],
            config["algo"],
            config["leaves"],
            config["features"],
            config["seed"],
        )
        policy = json.loads((run / "policy.json").read_text())
        assert int(row["active_parameters"]) == _count_parameters(policy)
        assert float(row["seconds"]) >= evaluations["train_seconds"]


def test_a_failing_trial_is_recorded_and_the_others_finish(first_sweep: Path) -> None:
    out = first_sweep / "out"
    (failed,) = [r for r in _rows(out) if r["status"] != "ok"]
    assert failed["status"] == "error" and failed["features"] == "9"
    assert "features (9) exceeds the 4 observation features" in failed["error"]
    assert failed["return_ir"] == "" and not Path(failed["run_dir"]).exists()
    summary = (out / "summary.md").read_text()
    assert "| icct/InvertedPendulum-v5 | sac L2 F1 | 2/2 |" in summary
    assert "| icct/InvertedPendulum-v5 | sac L2 F9 | 0/1 |" in summary
    assert (out / "pareto.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_resume_runs_only_what_did_not_finish(
    first_sweep: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = first_sweep / "out"
    capsys.readouterr()
    rows = {r["seed"] + r["features"]: r for r in _rows(out)}
    kept, killed = Path(rows["01"]["run_dir"]), Path(rows["11"]["run_dir"])
    kept_stamp = (kept / "model.zip").stat().st_mtime_ns
    # what a kill during seed 1's trial leaves: a run directory without its record
    for record in (out / "trials").glob(f"{killed.name}.json"):
        record.unlink()
    (killed / "policy.json").unlink()
    (killed / ".staging-x").mkdir()
    code = main(["sweep", str(first_sweep / "sweep.toml"), "-o", str(out), "--resume"])
    err = capsys.readouterr().err
    assert code == 1  # the impossible trial fails again
    assert "1 of 3 trials finished before, 2 to run" in err
    assert (kept / "model.zip").stat().st_mtime_ns == kept_stamp
    assert sorted(os.listdir(killed)) == [
        "config.json",
        "evaluations.json",
        "learning_curve.png",
        "model.zip",
        "policy.json",
    ]
    assert [r["status"] for r in _rows(out)] == ["ok", "ok", "error"]
    assert err.count("| ok ") == 1 and err.count("| FAILED ") == 1
