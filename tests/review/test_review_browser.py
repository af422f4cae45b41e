"""The studio and the report in a real browser: headless Chromium (Debian's package)
driven by Playwright. Screenshots land in build/ for people to look at."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

import verify
from icct.ir import digest, dump, load
from icct.review.report import build_report
from tests.review.test_review_report import nasty_policy
from tests.support.review_helpers import BUILD, browser, needs_chromium, watch

pytestmark = needs_chromium()

ROOT = Path(__file__).resolve().parents[2]
PENDULUM = ROOT / "examples/inverted_pendulum.json"
PROPS = ROOT / "examples/inverted_pendulum.props.toml"
URL = re.compile(r"icct studio: (http://127\.0\.0\.1:(\d+)/\?token=([A-Za-z0-9_-]{20,}))")


@pytest.fixture
def studio(tmp_path: Path) -> Iterator[tuple[str, Path]]:
    """``icct studio`` as a user starts it, and the address it printed."""
    saved = tmp_path / "saved.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys; from icct.cli import main; sys.exit(main())",
            "studio",
            str(PENDULUM),
            "--properties",
            str(PROPS),
            "--no-browser",
            "-o",
            str(saved),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=tmp_path,
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        m = URL.fullmatch(line.strip())
        assert m is not None, (line, proc.stderr.read() if proc.poll() is not None else "")
        yield m.group(1), saved
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def test_studio_edit_a_threshold_and_see_the_verdict_change(
    studio: tuple[str, Path], tmp_path: Path
) -> None:
    url, saved = studio
    with browser(tmp_path / "chromium") as context:
        page = context.new_page()
        problems = watch(page)
        page.goto(url)
        page.wait_for_selector("#picture g.node.split[data-node='0']")
        row = page.locator("tr.property[data-name='pushes right when the pole falls right']")
        assert row.locator(".verdict .badge").inner_text() == "proved"
        page.click("#picture g.node[data-node='0']")
        page.fill("#threshold", "0.15")
        page.press("#threshold", "Enter")
        page.wait_for_selector(
            "tr.property.changed[data-name='pushes right when the pole falls right']"
        )
        assert row.locator(".verdict .badge").inner_text() == "violated"
        assert "was proved" in row.locator(".verdict").inner_text()
        assert "pole_angle <= 0.013 → pole_angle <= 0.15" in page.inner_text("#changes")
        assert page.locator("#picture g.node.touched").count() == 4
        sha = page.get_attribute("#sha", "title")
        page.wait_for_selector(f"#plot[data-loaded='{sha}']")  # the map of the edited tree
        BUILD.mkdir(exist_ok=True)
        page.screenshot(path=str(BUILD / "studio.png"), full_page=True)
        # a bad number is refused on the page, and nothing changes
        page.fill("#threshold", "1e999")
        page.click("#apply")
        assert "not a finite number" in page.inner_text("#editor-error")
        # a leaf's law: without the cart_velocity term leaf 3 is gentle near upright
        gentle = page.locator("tr.property[data-name='gentle near upright']")
        assert gentle.locator(".verdict .badge").inner_text() == "violated"
        page.click("#picture g.node[data-node='3']")
        page.fill("#coef-0-1", "0")
        page.click("#apply")
        page.wait_for_selector("tr.property.changed[data-name='gentle near upright']")
        assert gentle.locator(".verdict .badge").inner_text() == "proved"
        # prune: the subtree at node 4 becomes a copy of leaf 5
        page.click("#picture g.node[data-node='4']")
        page.select_option("#replace-with", "5")
        page.click("#replace")
        page.wait_for_selector("#edits li:nth-child(3)")
        assert page.locator("#picture g.node").count() == 5
        assert "replaced by a leaf" in page.inner_text("#changes")
        page.click("#undo")
        page.wait_for_selector("#picture g.node[data-node='6']")
        page.click("#redo")
        page.wait_for_selector("#edits li:nth-child(3)")
        page.click("#save")
        page.wait_for_selector("#banner.ok")
        assert problems == []
    edited = load(saved)
    assert edited.metadata["edited_from"] == digest(load(PENDULUM))
    assert edited.nodes[0].threshold == 0.15 and len(edited.nodes) == 5
    assert [e["kind"] for e in edited.metadata["edits"]] == ["split", "leaf", "pruned"]


def test_report_renders_without_console_errors(tmp_path: Path) -> None:
    policy = load(PENDULUM)
    props = verify.load_properties(policy, PROPS)
    BUILD.mkdir(exist_ok=True)
    report = BUILD / "report.html"
    report.write_text(build_report(policy, properties=props, source=str(PENDULUM)))
    with browser(tmp_path / "chromium") as context:
        page = context.new_page()
        problems = watch(page)
        page.goto(report.as_uri())
        assert page.locator("tr.property").count() == len(props.properties)
        assert page.inner_text("#sha256") == digest(policy)
        assert page.locator("svg g.node").count() == len(policy.nodes)
        page.screenshot(path=str(BUILD / "report.png"), full_page=True)
        assert problems == []


@pytest.mark.parametrize("discrete", [False, True])
def test_a_hostile_report_runs_no_script(tmp_path: Path, discrete: bool) -> None:
    policy = nasty_policy(discrete)
    path = tmp_path / "evil.html"
    path.write_text(build_report(policy))
    dump(policy, tmp_path / "evil.json")
    with browser(tmp_path / "chromium") as context:
        page = context.new_page()
        problems = watch(page)
        page.goto(path.as_uri())
        assert page.evaluate("window.__pwned === undefined")
        assert page.title().startswith("Review report: </title><script>")
        assert [p for p in problems if "dialog" in p] == []
