"""Shared by the review tests: a small policy whose verdict one threshold edit flips, and
headless Chromium (Debian's package) driven by Playwright."""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from icct.ir import ConstantLeaf, Input, Output, Policy, Split

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
BUILD = Path(__file__).resolve().parents[2] / "build"

# u = 0 for x <= 5, else 10: "u <= 1 when x <= 6" is violated on (5, 6] and proved once the
# threshold is moved to 6 or beyond.
STEP_PROPS = """
[[property]]
name = "small when x <= 6"
assume = "x <= 6"
guarantee = "u <= 1"

[[property]]
name = "u within [0, 10]"
guarantee = "0 <= u <= 10"
"""


def step_policy(threshold: float = 5.0, name: str = "step") -> Policy:
    return Policy(
        name=name,
        inputs=(Input("x", "m", 0.0, 10.0), Input("y", "", 0.0, 1.0)),
        outputs=(Output("u", "N"),),
        nodes=(Split(0, "<=", threshold, 1, 2), ConstantLeaf((0.0,)), ConstantLeaf((10.0,))),
    )


def needs_chromium() -> Any:
    """Skip (saying why) unless Debian's chromium and the playwright package are here."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return pytest.mark.skip(reason="the playwright package is not installed (dev extra)")
    return pytest.mark.skipif(
        CHROMIUM is None,
        reason="chromium is not installed (make setup installs Debian's chromium when run as root)",
    )


@contextmanager
def browser(user_data: Path) -> Iterator[Any]:
    """A fresh headless Chromium context (its own empty user data directory)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            str(user_data),
            executable_path=CHROMIUM,
            headless=True,
            args=CHROMIUM_ARGS,
            viewport={"width": 1280, "height": 900},
        )
        try:
            yield context
        finally:
            context.close()


def watch(page: Any) -> list[str]:
    """Collect the page's console errors, uncaught exceptions and dialogs."""
    problems: list[str] = []
    page.on(
        "console",
        lambda m: (
            problems.append(f"console {m.type}: {m.text}")
            if m.type in ("error", "warning")
            else None
        ),
    )
    page.on("pageerror", lambda e: problems.append(f"page error: {e}"))

    def dialog(d: Any) -> None:
        problems.append(f"dialog: {d.message}")
        d.dismiss()

    page.on("dialog", dialog)
    return problems
