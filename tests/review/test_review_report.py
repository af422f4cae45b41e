"""The HTML review report: self-contained, complete (every property, the digest), and
immune to markup or script in the policy's names; `icct report` and `icct info --json`."""

from __future__ import annotations

import html.parser
import json
import re
from pathlib import Path
from typing import Any

import pytest

import verify
from export import generate_c
from icct.cli import main
from icct.ir import (
    CategoricalLeaf,
    Input,
    LinearLeaf,
    LinearOutput,
    Output,
    Policy,
    Split,
    Term,
    Transform,
    digest,
    dump,
    load,
)
from icct.review.report import build_report

PENDULUM = "examples/inverted_pendulum.json"
PROPS = "examples/inverted_pendulum.props.toml"
EVIL = '</title><script>window.__pwned=1</script><img src=x onerror="window.__pwned=2">'
EVIL_UNIT = '"><svg onload=alert(1)>'
EVIL_OUT = "<script>window.__pwned=3</script>&lt;out"


class Page(html.parser.HTMLParser):
    """Every element with its attributes, the text, and what the page would fetch."""

    URL_ATTRS = (
        "src",
        "href",
        "xlink:href",
        "action",
        "formaction",
        "srcset",
        "poster",
        "data",
        "background",
        "ping",
    )

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.text: list[str] = []
        self.in_style = False
        self.styles: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append((tag, dict(attrs)))
        self.in_style = tag == "style"

    def handle_endtag(self, tag: str) -> None:
        self.in_style = False

    def handle_data(self, data: str) -> None:
        (self.styles if self.in_style else self.text).append(data)

    def fetched(self) -> list[str]:
        urls = [v or "" for _, attrs in self.tags for k, v in attrs.items() if k in self.URL_ATTRS]
        urls += [
            tag for tag, _ in self.tags if tag in ("link", "iframe", "object", "embed", "base")
        ]
        for css in self.styles + [a.get("style") or "" for _, a in self.tags]:
            urls += re.findall(r"url\(([^)]*)\)|@import", css)
        return [u for u in urls if not u.startswith("data:")]


def parse(text: str) -> Page:
    page = Page()
    page.feed(text)
    page.close()
    return page


def test_the_report_is_self_contained_and_complete() -> None:
    policy = load(PENDULUM)
    props = verify.load_properties(policy, PROPS)
    text = build_report(policy, properties=props, source=PENDULUM)
    page = parse(text)
    assert page.fetched() == []
    assert not [t for t, _ in page.tags if t == "script"]
    assert not [k for _, a in page.tags for k in a if k.startswith("on")]
    csp = next(
        a["content"]
        for t, a in page.tags
        if t == "meta" and a.get("http-equiv") == "Content-Security-Policy"
    )
    assert "default-src 'none'" in (csp or "")
    sha = digest(policy)
    assert sha in generate_c(policy, prefix="p")["p.c"]  # the digest the C code carries
    assert text.count(sha) >= 2
    body = " ".join(page.text)
    rows = [a for t, a in page.tags if t == "tr" and a.get("class") == "property"]
    assert len(rows) == len(props.properties)
    for result in verify.check(policy, props):
        assert result.name in body
    for word in ("proved", "violated", "leaf boxes (exact)", "LP per leaf"):
        assert word in body
    # the exact bounds, as shortest round-trip doubles
    (force,) = verify.output_range(policy)
    assert repr(force.max.value) in body and repr(force.min.value) in body
    # the tree picture is inline SVG with one group per node; the plots are data URIs
    assert sum(1 for t, a in page.tags if t == "g" and "data-node" in a) == len(policy.nodes)
    assert any(
        t == "img" and (a.get("src") or "").startswith("data:image/png;base64,")
        for t, a in page.tags
    )
    assert "icct 0.1.0" in body or "icct" in body


def nasty_policy(discrete: bool = False) -> Policy:
    inputs = (
        Input(EVIL, EVIL_UNIT, 0.0, 1.0, description=EVIL),
        Input("y&amp;<b>", "m", -1.0, 1.0),
    )
    if discrete:
        return Policy(
            name=EVIL,
            inputs=inputs,
            outputs=(),
            actions=(EVIL, "<i>ok</i>"),
            nodes=(
                Split(0, "<=", 0.5, 1, 2),
                CategoricalLeaf((0.9, 0.1)),
                CategoricalLeaf((0.2, 0.8)),
            ),
            description=EVIL,
            metadata={EVIL: EVIL},
        )
    leaf = LinearLeaf((LinearOutput(0.5, (Term(0, 2.0), Term(1, -1.0))),))
    return Policy(
        name=EVIL,
        inputs=inputs,
        outputs=(Output(EVIL_OUT, EVIL_UNIT, Transform("clip", -1.0, 1.0), EVIL),),
        nodes=(Split(0, "<=", 0.5, 1, 2), leaf, LinearLeaf((LinearOutput(-0.5, (Term(1, 3.0),)),))),
        description=EVIL,
        metadata={EVIL: [EVIL]},
    )


@pytest.mark.parametrize("discrete", [False, True])
def test_names_from_the_policy_cannot_inject_markup(discrete: bool) -> None:
    policy = nasty_policy(discrete)
    guarantee = 'action != "<i>ok</i>"' if discrete else f"-1 <= `{EVIL_OUT}` <= 0.9"
    props = verify.loads_properties(
        policy,
        (
            f"[[property]]\nname = {json.dumps(EVIL)}\ndescription = {json.dumps(EVIL)}\n"
            f"guarantee = {json.dumps(guarantee)}\n"
        ),
    )
    text = build_report(policy, properties=props)
    page = parse(text)
    assert not [t for t, _ in page.tags if t in ("script", "iframe", "object", "embed")]
    assert not [(t, k) for t, a in page.tags for k in a if k.startswith("on")]
    assert [a for t, a in page.tags if t == "img"] == [
        a for t, a in page.tags if t == "img" and (a.get("src") or "").startswith("data:")
    ]
    assert page.fetched() == []
    # the text is all there, as text
    shown = " ".join(page.text)
    assert EVIL in shown and (discrete or EVIL_OUT in shown)
    assert "<script>" not in text and "<i>ok</i>" not in text and "&amp;<b>" not in text
    assert "y&amp;<b>" in shown


def test_icct_report_writes_the_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.html"
    assert (
        main(
            [
                "report",
                PENDULUM,
                "--properties",
                PROPS,
                "--plant",
                "examples/cartpole_plant.toml",
                "--init",
                "cart_position=-0.05:0.05,pole_angle=-0.02:0.02,cart_velocity=-0.05:0.05,"
                "pole_angular_velocity=-0.05:0.05",
                "--safe",
                "-0.2 <= pole_angle <= 0.2",
                "--horizon",
                "5",
                "--closed-loop-method",
                "intervals",
                "--map",
                "pole_angle,cart_velocity",
                "--env",
                "icct/InvertedPendulum-v5",
                "--episodes",
                "2",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    text = out.read_text()
    assert "Closed loop" in text and "intervals" in text.lower()
    assert "Rollouts in icct/InvertedPendulum-v5" in text
    assert "of the visited states lay inside the declared domain" in text
    assert "over pole_angle and cart_velocity" in text
    assert capsys.readouterr().out.strip() == f"wrote {out}"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--plant", "examples/cartpole_plant.toml"], "needs all of --plant"),
        (["--map", "pole_angle"], "two different input names"),
        (["--map", "pole_angle,nope"], "unknown input 'nope'"),
        (["--properties", "no/such.toml"], "cannot read property file"),
    ],
)
def test_icct_report_bad_input(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r.html"
    assert main(["report", PENDULUM, *argv, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("icct: error:") and message in err and err.count("\n") == 1
    assert not out.exists()


def test_info_json_gives_the_digest_the_c_code_carries(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    policy = load(PENDULUM)
    copy = tmp_path / "p.json"
    dump(policy.replace(name="other"), copy)
    for path, p in ((PENDULUM, policy), (str(copy), load(copy))):
        assert main(["info", path, "--json"]) == 0
        sha = json.loads(capsys.readouterr().out)["sha256"]
        assert re.fullmatch(r"[0-9a-f]{64}", sha)
        assert sha in generate_c(p, prefix="p")["p.c"]
    assert digest(policy) != digest(load(copy))


def test_repr_for_notebooks() -> None:
    policy = nasty_policy()
    page = parse(policy._repr_html_())
    assert not [t for t, _ in page.tags if t == "script"]
    assert not [k for _, a in page.tags for k in a if k.startswith("on")]
    assert digest(policy) in policy._repr_html_()
    svg: Any = load(PENDULUM)._repr_svg_()
    assert svg is not None and "<svg" in svg and "pole_angle" in svg


def test_icct_report_closed_loop_forever(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--horizon inf asks for a forward-invariant set; the car-following loop has one."""
    out = tmp_path / "r.html"
    assert (
        main(
            [
                "report",
                "examples/car_following.json",
                "--plant",
                "examples/car_following_plant.toml",
                "--init",
                "gap=15:25,relative_speed=-2:2",
                "--safe",
                "gap >= 5 and gap <= 100",
                "--horizon",
                "inf",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    text = out.read_text()
    assert "forever (a forward-invariant set)" in text and "safe" in text
    assert "inf steps" not in text and "None steps" not in text
    assert "forever" in capsys.readouterr().err
