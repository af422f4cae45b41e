"""Every witness, bound and radius the text output prints reads back as the same double, so a
reviewer who pastes a printed counterexample into ``icct eval`` sees the reported result."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from icct.cli import main
from icct.display import number
from icct.ir import evaluate, load

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
PENDULUM = str(EXAMPLES / "inverted_pendulum.json")
LANE = str(EXAMPLES / "lane_change.json")
POINT = "cart_position=0.1,pole_angle=0.05,cart_velocity=0,pole_angular_velocity=0.5"


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str]:
    code = main(list(argv))
    return code, capsys.readouterr().out


def _point(text: str) -> dict[str, float]:
    """``name = value unit, ...`` (as printed) -> {name: float(value)}."""
    pairs = re.findall(r"(\w+) = (\S+?)(?:[ ,]|$)", text)
    return {name: float(value) for name, value in pairs}


def _after(line: str, word: str) -> str:
    return line.split(word, 1)[1].split(" (leaf")[0]


def test_the_issue_counterexample_replays_in_eval(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    props = tmp_path / "p.toml"
    props.write_text(
        '[[property]]\nname = "P"\nassume = "headway <= 30 and speed <= 10"\n'
        "guarantee = 'action != \"keep_lane\"'\n"
    )
    code, out = run(capsys, "verify", LANE, str(props))
    assert code == 1
    line = next(ln for ln in out.splitlines() if "counterexample:" in ln)
    x = _point(_after(line, "counterexample: "))
    assert x["headway"] == 15.000000000000002
    code, replay = run(
        capsys, "eval", LANE, "--input", ",".join(f"{k}={v!r}" for k, v in x.items()), "--json"
    )
    assert json.loads(replay)["action"] == "keep_lane"


def test_verify_text_equals_json_exactly(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    props = str(EXAMPLES / "inverted_pendulum.props.toml")
    _, out = run(capsys, "verify", PENDULUM, props, "--json", str(tmp_path / "r.json"))
    doc = (tmp_path / "r.json").read_text()
    results = {r["name"]: r for r in json.loads(doc)["properties"]}
    lines = out.splitlines()
    checked = 0
    for k, line in enumerate(lines):
        if "counterexample:" not in line:
            continue
        name = lines[k - 1].split(None, 1)[1].rsplit("  ", 2)[0].strip()
        name = re.split(r"\s{2,}", name)[0]
        r = results[name]
        assert _point(_after(line, "counterexample: ")) == r["counterexample"]
        assert _point(lines[k + 1]) == r["outputs"]
        checked += 1
    assert checked == 2


def test_bounds_text_is_the_exact_extreme_at_the_printed_witness(
    capsys: pytest.CaptureFixture[str],
) -> None:
    policy = load(PENDULUM)
    _, out = run(capsys, "bounds", PENDULUM)
    lines = out.splitlines()
    lo, hi = (float(v) for v in re.findall(r"force: (\S+) \.\. (\S+) N", out)[0])
    for value, word in ((lo, "min at "), (hi, "max at ")):
        line = next(ln for ln in lines if word in ln)
        x = _point(_after(line, word))
        assert float(evaluate(policy, [x[n] for n in policy.input_names])[0]) == value


def test_robustness_text_radius_and_witness_are_exact(capsys: pytest.CaptureFixture[str]) -> None:
    policy = load(PENDULUM)
    _, out = run(capsys, "robustness", PENDULUM, "--point", POINT, "--allowed", "force=0:")
    _, doc = run(
        capsys, "robustness", PENDULUM, "--point", POINT, "--allowed", "force=0:", "--json"
    )
    r = json.loads(doc)
    radius = float(re.search(r"outside \[0, inf\]: (\S+) ", out).group(1))  # type: ignore
    assert radius == r["radius"]
    line = next(ln for ln in out.splitlines() if ln.lstrip().startswith("at "))
    x = _point(_after(line, "at "))
    assert x == r["witness"]
    value = float(line.rsplit("force = ", 1)[1].split()[0])
    assert value == r["value"] == float(evaluate(policy, [x[n] for n in policy.input_names])[0])


def test_switching_text_equals_json_exactly(capsys: pytest.CaptureFixture[str]) -> None:
    _, out = run(capsys, "switching", PENDULUM)
    _, doc = run(capsys, "switching", PENDULUM, "--json")
    jumps = json.loads(doc)["jumps"]
    lines = out.splitlines()
    assert len(lines) == len(jumps)
    for line, j in zip(lines, jumps, strict=True):
        assert float(re.search(r"jumps (\S+) ", line).group(1)) == j["jump"]  # type: ignore
        if not j["exact"]:
            assert float(re.search(r"at most (\S+) ", line).group(1)) == j["bound"]  # type: ignore
        assert float(re.search(r"crosses (\S+),", line).group(1)) == j["at"]  # type: ignore
        assert _point(line.split(", at ", 1)[1]) == j["witness"]


@given(st.floats(allow_nan=False))
def test_number_reads_back_as_the_same_double(x: float) -> None:
    text = number(x)
    assert float(text) == x and math.copysign(1.0, float(text)) == math.copysign(1.0, x)
    assert len(text) <= len(repr(x))
