"""`icct rollout` checks input names against the env's schema, counts the steps outside the
declared domain, and records every step (CSV that reads back to the same doubles) and a plot."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest

from icct.cli import main
from icct.ir import Input, dump, evaluate, in_domain, leaf_index, load
from icct.train.rollout import record, rollout

PENDULUM_ENV = "icct/InvertedPendulum-v5"
PENDULUM = "examples/inverted_pendulum.json"


def _write(tmp_path: Path, inputs: tuple[Input, ...], name: str) -> str:
    policy = load(PENDULUM)
    path = tmp_path / name
    dump(policy.replace(inputs=inputs), path)
    return str(path)


@pytest.mark.parametrize("change", ["swap", "rename"])
def test_inputs_that_do_not_match_the_schema_are_refused(
    change: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    inputs = list(load(PENDULUM).inputs)
    if change == "swap":
        inputs[2], inputs[3] = inputs[3], inputs[2]
    else:
        inputs[0] = Input("slider", inputs[0].unit, inputs[0].low, inputs[0].high)
    path = _write(tmp_path, tuple(inputs), "p.json")
    assert main(["rollout", path, "--env", PENDULUM_ENV, "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("icct: error:") and err.count("\n") == 1
    assert ", ".join(i.name for i in inputs) in err
    assert "cart_position, pole_angle, cart_velocity, pole_angular_velocity" in err


def test_record_keeps_every_step_exactly(tmp_path: Path) -> None:
    policy = load(PENDULUM)
    trace = record(policy, PENDULUM_ENV, 2, seed=3)
    assert trace.returns == rollout(policy, PENDULUM_ENV, 2, seed=3)
    assert trace.steps == len(trace.reward) > 2
    for e, ret in enumerate(trace.returns):
        assert trace.reward[trace.episode == e].sum() == pytest.approx(ret, rel=1e-12)
    rows = list(csv.DictReader(io.StringIO(trace.csv())))
    assert len(rows) == trace.steps
    X = np.array([[float(r[n]) for n in policy.input_names] for r in rows])
    assert np.array_equal(X, trace.inputs)  # shortest round-trip text: the same doubles
    y = np.array([float(r["force"]) for r in rows])
    assert np.array_equal(y, evaluate(policy, X)[:, 0])
    assert [int(r["leaf"]) for r in rows] == list(leaf_index(policy, X))
    assert [r["in_domain"] == "true" for r in rows] == list(in_domain(policy, X))
    assert [int(r["step"]) for r in rows if r["episode"] == "0"] == list(
        range(int((trace.episode == 0).sum()))
    )


def test_steps_outside_the_domain_are_counted(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    inputs = list(load(PENDULUM).inputs)
    inputs[3] = Input(inputs[3].name, inputs[3].unit, -0.05, 0.05)  # a narrow domain
    path = _write(tmp_path, tuple(inputs), "narrow.json")
    trace = record(load(path), PENDULUM_ENV, 1)
    outside = int((np.abs(trace.inputs[:, 3]) > 0.05).sum())
    assert 0 < outside == trace.outside
    out_csv, out_png = tmp_path / "t.csv", tmp_path / "t.png"
    assert (
        main(
            [
                "rollout",
                path,
                "--env",
                PENDULUM_ENV,
                "--episodes",
                "1",
                "--record",
                str(out_csv),
                "--plot",
                str(out_png),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert f"{outside} of {trace.steps} steps had an observation outside" in text
    assert out_png.read_bytes()[:4] == b"\x89PNG"
    assert out_csv.read_text() == trace.csv()
    assert main(["rollout", path, "--env", PENDULUM_ENV, "--episodes", "1", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["steps_outside_domain"] == outside and doc["steps"] == trace.steps
    assert sum(doc["leaf_visits"].values()) == trace.steps


def test_plot_must_be_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        main(["rollout", PENDULUM, "--env", PENDULUM_ENV, "--plot", str(tmp_path / "t.svg")]) == 2
    )
    assert "ending in .png" in capsys.readouterr().err
