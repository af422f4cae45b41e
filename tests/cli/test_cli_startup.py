"""The command line starts with what a command needs: ``icct info`` (and ``--help``)
import none of numpy, z3, cvxpy, graphviz, scipy; ``bounds`` and L∞ ``robustness`` import
numpy but no solver. `info` and `--help` import no tempfile, fractions or decimal either
(several ms each)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).resolve().parents[2] / "examples").glob("*.json"))
HEAVY = ("numpy", "z3", "cvxpy", "graphviz", "scipy", "control", "sklearn", "torch")
# standard modules a few commands use, each several ms to import
SLOW = ("tempfile", "fractions", "decimal")


def imported(argv: list[str], modules: tuple[str, ...] = HEAVY) -> list[str]:
    """Which of ``modules`` running ``icct argv`` in a fresh interpreter loads."""
    code = (
        "import sys, json\nfrom icct.cli import main\n"
        f"try:\n    main({argv!r})\nexcept SystemExit:\n    pass\n"
        f"print(json.dumps([m for m in {modules!r} if m in sys.modules]))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda p: p.name)
def test_info_imports_nothing_heavy(example: Path) -> None:
    assert imported(["info", str(example)]) == []
    assert imported(["info", str(example), "--json"]) == []
    assert imported(["info", str(example)], SLOW) == []


def test_help_imports_nothing_heavy() -> None:
    assert imported(["--help"]) == []
    assert imported(["--help"], SLOW) == []


def test_bounds_and_linf_robustness_import_no_solver() -> None:
    pendulum = str(EXAMPLES[[p.name for p in EXAMPLES].index("inverted_pendulum.json")])
    assert imported(["bounds", pendulum]) == ["numpy"]
    point = "cart_position=0.1,pole_angle=0.05,cart_velocity=0,pole_angular_velocity=0.5"
    assert imported(
        ["robustness", pendulum, "--point", point, "--output", "force", "--allowed", "0:"]
    ) == ["numpy"]
