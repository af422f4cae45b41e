"""icct verify --method lp and vacuous proofs: marked in the table, the JSON and JUnit, and
--strict makes them fail."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from icct.cli import main

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
PENDULUM = str(EXAMPLES / "inverted_pendulum.json")
PROPS = str(EXAMPLES / "inverted_pendulum.props.toml")


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_lp_method_decides_the_example_like_z3(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "verify", PENDULUM, PROPS, "--method", "lp", "--json", "-")
    assert code == 1
    lp = json.loads(out)["properties"]
    code, out, _ = run(capsys, "verify", PENDULUM, PROPS, "--method", "smt", "--json", "-")
    smt = json.loads(out)["properties"]
    assert [r["status"] for r in lp] == [r["status"] for r in smt]
    assert all(r["method"].startswith("LP per leaf") for r in lp)


def test_lp_method_refuses_a_non_linear_property_before_deciding_any(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    props = tmp_path / "p.toml"
    props.write_text(
        '[[property]]\nname = "fine"\nguarantee = "force <= 3"\n'
        '[[property]]\nname = "mixed"\nguarantee = "force - pole_angle <= 3"\n'
    )
    code, out, err = run(capsys, "verify", PENDULUM, str(props), "--method", "lp")
    assert code == 2 and "PROVED" not in out
    assert err.startswith("icct: error:") and "mixed" in err and err.count("\n") == 1


def test_vacuous_proof_is_marked_and_strict_fails(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    props = tmp_path / "v.toml"
    props.write_text(
        '[[property]]\nname = "never"\n'
        'assume = "pole_angle + cart_position >= 5"\nguarantee = "force >= 100"\n'
        '[[property]]\nname = "real"\nguarantee = "force <= 3"\n'
    )
    xml = tmp_path / "v.xml"
    code, out, _ = run(capsys, "verify", PENDULUM, str(props), "--junit", str(xml))
    assert code == 0
    assert "VACUOUS" in out and "1 vacuously" in out
    code, out, _ = run(capsys, "verify", PENDULUM, str(props), "--json", "-")
    doc = {r["name"]: r for r in json.loads(out)["properties"]}
    assert doc["never"]["status"] == "proved" and doc["never"]["vacuous"] is True
    assert doc["real"]["vacuous"] is False
    case = next(c for c in ET.parse(xml).iter("testcase") if c.get("name") == "never")
    assert case.find("properties/property[@name='vacuous']") is not None
    assert case.find("failure") is None
    code, _, _ = run(capsys, "verify", PENDULUM, str(props), "--strict")
    assert code == 1
