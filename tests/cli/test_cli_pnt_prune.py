"""``icct pnt specialize --prune`` writes the person's tree without what their domain never
reaches, as ``icct specialize --prune`` does (no training: a run directory by hand)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from icct.cli import main
from icct.ir import evaluate, load, reachable

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_pnt_specialize_prune_drops_unreachable_nodes_and_keeps_the_function(
    tmp_path: Path,
) -> None:
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(EXAMPLES / "lane_change.json", run / "policy.json")
    (run / "embeddings.json").write_text(json.dumps({"train": [[0.5]], "heldout": [[-0.5]]}))
    plain, pruned = tmp_path / "a.json", tmp_path / "b.json"
    argv = ["pnt", "specialize", str(run), "--person", "train:0"]
    assert main([*argv, "-o", str(plain)]) == 0
    assert main([*argv, "--prune", "-o", str(pruned)]) == 0
    a, b = load(plain), load(pruned)
    assert len(reachable(a)) < len(a.nodes)  # leaf 8 of the example stays without --prune
    assert len(reachable(b)) == len(b.nodes)
    x = np.random.default_rng(0).uniform([0, 0, 0], [100, 100, 40], size=(2000, 3))
    assert np.array_equal(evaluate(a, x), evaluate(b, x))
    assert b.description is not None and b.description.startswith("Pruned")
