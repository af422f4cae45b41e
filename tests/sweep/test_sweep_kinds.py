"""A sweep's distillation and PNT trials (the function each Ray worker runs, here in
process): their rows are their run directories' own results."""

from __future__ import annotations

import json
from pathlib import Path

from icct.sweep import check_trials, parse_doc
from icct.sweep.trial import run_trial


def test_distill_and_pnt_trials_report_their_run_directories(tmp_path: Path) -> None:
    trials = parse_doc(
        {
            "seeds": [0],
            "grid": [
                {
                    "kind": "distill",
                    "env": "icct/InvertedPendulum-v5",
                    "expert": "tests.support.distill_experts:linear",
                    "leaves": [1],
                    "features": [2],
                    "iterations": 1,
                    "samples": 300,
                    "epochs": 2,
                    "eval_episodes": 1,
                    "validation_episodes": 1,
                },
                {"kind": "pnt", "datasets": ["lowdim"], "quick": True, "epochs": 2},
            ],
        }
    )
    check_trials(trials)
    distill, pnt = (run_trial(t, tmp_path) for t in trials)
    assert distill["status"] == pnt["status"] == "ok", (distill["error"], pnt["error"])

    evaluations = json.loads((Path(distill["run_dir"]) / "evaluations.json").read_text())
    ir = evaluations["final"]["ir"]
    assert (distill["algo"], distill["leaves"], distill["features"]) == ("distill", 1, 2)
    assert distill["return_ir"] == sum(ir) / len(ir)
    assert distill["steps"] == evaluations["labelled_states"]
    # one leaf, one output, two terms: bias + 2 x (feature, coefficient)
    assert distill["active_parameters"] == 5

    metrics = json.loads((Path(pnt["run_dir"]) / "metrics.json").read_text())
    assert (pnt["env"], pnt["algo"], pnt["seed"]) == ("pnt/lowdim", "pnt", 0)
    assert (pnt["return_ir"], pnt["return_torch"]) == (metrics["accuracy_ir"], metrics["accuracy"])
    assert pnt["leaves"] == 2 ** metrics["config"]["depth"] and pnt["steps"] == 2
