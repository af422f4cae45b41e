"""icct sweep's outputs from trial records (no Ray): results.csv, the summary's medians and
quartiles beside Table 7.1, the Pareto plot, and the MLP actor's parameter count."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from icct.sweep import parse_doc, parse_sweep
from icct.sweep.results import COLUMNS, _front, summary_markdown, write_outputs
from icct.sweep.table71 import table_row
from icct.sweep.trial import base_record

ENV = "icct/InvertedPendulum-v5"
REPO = Path(__file__).resolve().parents[2]


def _records(out: Path, returns: list[float]) -> tuple[list, dict]:
    trials = parse_doc(
        {"env": ENV, "leaves": [4], "features": [2], "seeds": list(range(len(returns) + 1))}
    )
    records = {}
    for trial, ret in zip(trials, returns, strict=False):  # the last trial never ran
        records[trial.name] = {
            **base_record(trial, out),
            "status": "ok",
            "steps": 100,
            "return_ir": ret,
            "return_torch": ret,
            "active_parameters": 26,
            "seconds": 10.0,
        }
    return trials, records


def test_the_summary_has_median_quartiles_and_the_dissertations_row(tmp_path: Path) -> None:
    trials, records = _records(tmp_path, [10.0, 20.0, 30.0, 40.0, 1000.0])
    text = summary_markdown(
        trials,
        [records.get(t.name) or {**base_record(t, tmp_path), "status": "not run"} for t in trials],
    )
    # 5 values: median 30, inclusive quartiles 20 and 40, range 10-1000; 5 of 6 trials ran
    assert (
        "| icct/InvertedPendulum-v5 | sac L4 F2 | 5/6 | 30.0 [20.0-40.0] (10.0-1000.0) "
        "| 26 | 10 | ICCT-2-feature: 1000.0 ± 0.0 (4 leaves, 29 params) |" in text
    )
    assert "sac L4 F2 seed 5 on icct/InvertedPendulum-v5: not run" in text


def test_results_csv_has_a_row_per_trial_with_exact_numbers(tmp_path: Path) -> None:
    trials, records = _records(tmp_path, [0.1 + 0.2, 1 / 3])
    write_outputs(tmp_path, trials, records)
    with open(tmp_path / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == COLUMNS
    assert [float(r["return_ir"]) for r in rows[:2]] == [0.1 + 0.2, 1 / 3]  # round trip
    assert [r["status"] for r in rows] == ["ok", "ok", "not run"]
    assert (tmp_path / "pareto.png").read_bytes()[:4] == b"\x89PNG"


def test_the_pareto_front_keeps_only_undominated_points() -> None:
    points = [(10, 5.0), (20, 4.0), (20, 9.0), (40, 9.0), (80, 12.0), (5, 1.0)]
    assert _front(points) == [(5, 1.0), (10, 5.0), (20, 9.0), (80, 12.0)]


def test_the_bench_config_is_table_7_1s_rows_and_checks() -> None:
    from icct.sweep import check_trials

    trials = parse_sweep(REPO / "bench" / "sweeps" / "table71.toml")
    check_trials(trials)
    methods = {(t.settings["env_id"], table_row(t.kind, t.settings).method) for t in trials}
    for env in ("icct/InvertedPendulum-v5", "icct/LunarLanderContinuous-v3"):
        assert {m for e, m in methods if e == env} == {
            "ICCT-static",
            "ICCT-1-feature",
            "ICCT-2-feature",
            "ICCT-3-feature",
            "ICCT-complete",
            "MLP-Max",
        }
    for t in trials:  # each tree has the leaves its Table 7.1 row reports
        row = table_row(t.kind, t.settings)
        assert row.leaves == t.settings.get("leaves")
    assert len({t.settings["seed"] for t in trials}) >= 10


def test_the_small_bench_config_checks_and_every_tree_has_its_row() -> None:
    """bench/sweeps/table71_small.toml: every trial is valid, each tree (SAC-trained or
    distilled) is beside the Table 7.1 row with its leaves, on fresh seeds 300-309."""
    from icct.sweep import check_trials

    trials = parse_sweep(REPO / "bench" / "sweeps" / "table71_small.toml")
    check_trials(trials)
    for t in trials:
        row = table_row(t.kind, t.settings)
        assert row is not None, t.label
        assert row.leaves == t.settings.get("leaves")
    assert {t.settings["seed"] for t in trials} == set(range(300, 310))
    assert {t.kind for t in trials} == {"train", "distill"}


def test_a_distilled_tree_is_beside_the_sac_trained_row(tmp_path: Path) -> None:
    trials = parse_doc(
        {
            "kind": "distill",
            "env": "icct/LunarLanderContinuous-v3",
            "expert": "bench.experts:lunar_lander",
            "leaves": [8],
            "features": [2],
            "seeds": [0],
        }
    )
    record = {**base_record(trials[0], tmp_path), "status": "ok", "return_ir": 250.0}
    record.update(return_torch=250.0, active_parameters=100, seconds=5.0, steps=10)
    text = summary_markdown(trials, [record])
    assert "| SAC-trained ICCT-2-feature: 258.4 ± 7.0 (8 leaves, 101 params) |" in text


def test_an_mlp_actor_counts_as_table_7_1s_mlp_max(tmp_path: Path) -> None:
    from dataclasses import asdict

    from icct.recipe import TrainConfig
    from icct.sweep.trial import mlp_actor_parameters
    from icct.train import make_agent

    for env, params in ((ENV, 67329), ("icct/LunarLanderContinuous-v3", 68610)):
        config = TrainConfig(env, actor="mlp")
        run = tmp_path / env.replace("/", "_")
        run.mkdir()
        make_agent(config).save(run / "model.zip")
        (run / "config.json").write_text(json.dumps(asdict(config)))
        assert mlp_actor_parameters(run) == params
