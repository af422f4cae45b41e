"""icct bounds / robustness / verify / switching: documented forms, exit codes, replayed
answers (checked here with the reference evaluator and sampling), clean errors."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from icct.cli import main
from icct.ir import evaluate, in_domain, leaf_index, load

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
PENDULUM = str(EXAMPLES / "inverted_pendulum.json")
PROPS = str(EXAMPLES / "inverted_pendulum.props.toml")
LANE = str(EXAMPLES / "lane_change.json")
POINT = "cart_position=0.1,pole_angle=0.05,cart_velocity=0,pole_angular_velocity=0.5"
X0 = [0.1, 0.05, 0.0, 0.5]


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _domain_samples(policy_path: str, n: int, seed: int = 0) -> np.ndarray:
    p = load(policy_path)
    lo = np.array([i.low for i in p.inputs])
    hi = np.array([i.high for i in p.inputs])
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, len(lo)))


def test_bounds_json_is_attained_and_never_beaten_by_sampling(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, out, _ = run(capsys, "bounds", PENDULUM, "--json")
    assert code == 0
    (doc,) = json.loads(out)["outputs"]
    p = load(PENDULUM)
    assert doc["name"] == "force" and doc["min"] <= doc["max"]
    for key, arg in (("min", "argmin"), ("max", "argmax")):
        x = [doc[arg][n] for n in p.input_names]
        assert in_domain(p, x) and float(evaluate(p, x)[0]) == doc[key]
        assert leaf_index(p, x) == doc[f"{key}_leaf"]
    y = evaluate(p, _domain_samples(PENDULUM, 20_000))[:, 0]
    assert y.min() >= doc["min"] and y.max() <= doc["max"]


def test_bounds_box_narrows_and_discrete_lists_actions(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "bounds", PENDULUM, "--box", "pole_angle=0.05:0.1", "--json")
    (doc,) = json.loads(out)["outputs"]
    assert code == 0 and 0.05 <= doc["argmin"]["pole_angle"] <= 0.1
    code, out, _ = run(capsys, "bounds", LANE, "--json")
    lane = load(LANE)
    actions = json.loads(out)["actions"]
    assert code == 0 and actions
    for a in actions:
        x = [a["witness"][n] for n in lane.input_names]
        assert lane.actions[evaluate(lane, x)] == a["name"]
    taken = {lane.actions[k] for k in evaluate(lane, _domain_samples(LANE, 5000))}
    assert taken <= {a["name"] for a in actions}
    code, out, _ = run(capsys, "bounds", LANE)
    assert code == 0 and "actions taken" in out


def test_robustness_witness_leaves_the_range_at_its_radius(
    capsys: pytest.CaptureFixture[str],
) -> None:
    p = load(PENDULUM)
    code, out, _ = run(
        capsys, "robustness", PENDULUM, "--point", POINT, "--allowed", "force=0:", "--json"
    )
    doc = json.loads(out)
    assert code == 0 and doc["norm"] == "inf"
    w = np.array([doc["witness"][n] for n in p.input_names])
    assert in_domain(p, w) and float(evaluate(p, w)[0]) == doc["value"] < 0
    assert np.max(np.abs(w - X0)) <= doc["radius"]
    # nothing sampled strictly inside the radius leaves the range
    rng = np.random.default_rng(1)
    r = doc["radius"] * (1 - 1e-9)
    near = np.clip(
        X0 + rng.uniform(-r, r, size=(20_000, 4)),
        [i.low for i in p.inputs],
        [i.high for i in p.inputs],
    )
    assert (evaluate(p, near)[:, 0] >= 0).all()


def test_robustness_reports_null_when_nothing_leaves_the_range(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, out, _ = run(
        capsys, "robustness", PENDULUM, "--point", POINT, "--allowed", "force=-3:3", "--json"
    )
    doc = json.loads(out)
    assert code == 0 and doc["radius"] is None and doc["witness"] is None
    code, out, _ = run(capsys, "robustness", PENDULUM, "--point", POINT, "--allowed", "force=-3:3")
    assert code == 0 and out.startswith("robust")


def test_robustness_features_and_csv(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, out, _ = run(
        capsys,
        "robustness",
        PENDULUM,
        "--point",
        POINT,
        "--allowed",
        "force=0:",
        "--features",
        "cart_velocity",
        "--json",
    )
    doc = json.loads(out)
    assert code == 0
    if doc["witness"] is not None:
        assert [
            doc["witness"][n] for n in ("cart_position", "pole_angle", "pole_angular_velocity")
        ] == [0.1, 0.05, 0.5]
    csv = tmp_path / "points.csv"
    csv.write_text(
        "cart_position,pole_angle,cart_velocity,pole_angular_velocity\n0.1,0.05,0,0.5\n0,0,0,0\n"
    )
    out_csv = tmp_path / "radii.csv"
    code, _, _ = run(
        capsys,
        "robustness",
        PENDULUM,
        "--csv",
        str(csv),
        "--allowed",
        "force=-1:1",
        "-o",
        str(out_csv),
    )
    lines = out_csv.read_text().splitlines()
    assert code == 0 and len(lines) == 3 and lines[0].split(",")[4] == "radius"
    assert lines[1].split(",")[4] == "0.0"  # force at the first point is 2.79: outside


def _props(tmp_path: Path, text: str) -> str:
    f = tmp_path / "p.toml"
    f.write_text(text)
    return str(f)


def test_verify_exit_codes(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    proved = _props(tmp_path, '[[property]]\nname = "a"\nguarantee = "-3 <= force <= 3"\n')
    assert run(capsys, "verify", PENDULUM, proved)[0] == 0
    assert run(capsys, "verify", PENDULUM, PROPS)[0] == 1
    unknown = _props(
        tmp_path, '[[property]]\nname = "tanh in a sum"\nguarantee = "force + pole_angle <= 10"\n'
    )
    code, out, _ = run(capsys, "verify", PENDULUM, unknown)
    assert code == 3 and "UNKNOWN" in out and "tanh_affine" in out


def test_verify_json_and_junit(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    js, junit = tmp_path / "v.json", tmp_path / "v.xml"
    code, out, _ = run(capsys, "verify", PENDULUM, PROPS, "--json", str(js), "--junit", str(junit))
    assert code == 1 and "VIOLATED" in out and "PROVED" in out
    results = json.loads(js.read_text())["properties"]
    p = load(PENDULUM)
    assert {r["status"] for r in results} == {"proved", "violated"}
    for r in results:
        assert set(r) >= {"name", "status", "method", "counterexample", "seconds"}
        if r["status"] == "violated":
            x = [r["counterexample"][n] for n in p.input_names]
            assert in_domain(p, x) and r["outputs"]["force"] == float(evaluate(p, x)[0])
        else:
            assert r["counterexample"] is None
    suite = ET.parse(junit).getroot().find("testsuite")
    assert suite is not None and int(suite.get("tests", "0")) == len(results)
    failures = [c for c in suite.iter("testcase") if c.find("failure") is not None]
    assert len(failures) == sum(r["status"] == "violated" for r in results)
    code, out, _ = run(capsys, "verify", PENDULUM, PROPS, "--json", "-")
    assert code == 1 and len(json.loads(out)["properties"]) == len(results)


def test_verify_counterexample_breaks_the_guarantee_exactly(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    props = _props(
        tmp_path,
        '[[property]]\nname = "small"\n'
        'assume = "pole_angle <= 0 and pole_angular_velocity <= 0"\n'
        'guarantee = "force >= -0.1"\n',
    )
    js = tmp_path / "v.json"
    code, _, _ = run(capsys, "verify", PENDULUM, props, "--json", str(js))
    (r,) = json.loads(js.read_text())["properties"]
    p = load(PENDULUM)
    x = [r["counterexample"][n] for n in p.input_names]
    assert code == 1 and x[1] <= 0 and x[3] <= 0
    assert Fraction(float(evaluate(p, x)[0])) < Fraction("-0.1")


def test_verify_discrete_policy(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    props = _props(
        tmp_path,
        '[[property]]\nname = "any action"\nguarantee = '
        '"action == \\"keep_lane\\" or action == \\"change_left\\" or '
        'action == \\"slow_down\\""\n[[property]]\nname = "never slow"\n'
        'guarantee = "action != \\"slow_down\\""\n',
    )
    js = tmp_path / "v.json"
    code, _, _ = run(capsys, "verify", LANE, props, "--json", str(js))
    first, second = json.loads(js.read_text())["properties"]
    lane = load(LANE)
    assert code == 1 and first["status"] == "proved" and second["status"] == "violated"
    x = [second["counterexample"][n] for n in lane.input_names]
    assert lane.actions[evaluate(lane, x)] == "slow_down" == second["action"]


def test_switching_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "switching", PENDULUM, "--json", "--top", "2")
    jumps = json.loads(out)["jumps"]
    p = load(PENDULUM)
    assert code == 0 and len(jumps) == 2 and jumps[0]["jump"] >= jumps[1]["jump"]
    for j in jumps:
        low = np.array([j["witness"][n] for n in p.input_names])
        high = low.copy()
        k = p.input_names.index(j["feature"])
        high[k] = np.nextafter(low[k], np.inf)
        assert leaf_index(p, low) == j["low_leaf"] and leaf_index(p, high) == j["high_leaf"]
        assert abs(float(evaluate(p, high)[0] - evaluate(p, low)[0])) == j["jump"]
        assert j["jump"] <= j["bound"]


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (
            ["robustness", PENDULUM, "--point", POINT, "--allowed", "forc=0:1"],
            "unknown output 'forc'",
        ),
        (
            ["robustness", PENDULUM, "--point", POINT, "--allowed", "force=1"],
            "not of the form lo:hi",
        ),
        (["robustness", PENDULUM, "--point", POINT, "--allowed", "force=2:1"], "low 2 > high 1"),
        (["robustness", PENDULUM, "--allowed", "force=0:1"], "exactly one of"),
        (
            [
                "robustness",
                PENDULUM,
                "--point",
                POINT,
                "--allowed",
                "force=0:1",
                "--features",
                "speed",
            ],
            "speed",
        ),
        (["bounds", PENDULUM, "--box", "pole_angle=1:2"], "does not meet"),
        (["verify", PENDULUM, "/nonexistent.toml"], "cannot read property file"),
    ],
)
def test_bad_arguments_give_one_line_and_status_2(
    capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    code, _, err = run(capsys, *argv)
    assert code == 2 and err.count("\n") == 1 and needle in err and "Traceback" not in err


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ('[[property]]\nname = "x"\nguarantee = "forc <= 1"\n', "did you mean 'force'"),
        ('[[property]]\nname = "x"\nguarantee = "force * pole_angle <= 1"\n', "non-linear"),
        ('[[property]]\nname = "x"\nguarantee = "__import__(\\"os\\")"\n', "calls are not allowed"),
        (
            '[[property]]\nname = "x"\nassume = "force <= 1"\nguarantee = "force <= 1"\n',
            "assumption may only mention inputs",
        ),
        ('[[property]\nname = "x"\n', "not valid TOML"),
        (
            '[domain]\nspeed = [0, 1]\n[[property]]\nname = "x"\nguarantee = "force <= 1"\n',
            "unknown input 'speed'",
        ),
    ],
)
def test_bad_property_files_give_one_line_and_status_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, text: str, needle: str
) -> None:
    code, out, err = run(capsys, "verify", PENDULUM, _props(tmp_path, text))
    assert code == 2 and err.count("\n") == 1 and needle in err and "Traceback" not in err
    assert out == ""
