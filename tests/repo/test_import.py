"""The IR stays light: importing it (or the CLI, verify, export) never imports torch,
scikit-learn, or the slow-to-import cvxpy and python-control (loaded when first used)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys

import pytest


@pytest.mark.parametrize("module", ["icct", "icct.ir", "icct.cli", "verify", "export"])
def test_import_does_not_pull_heavy_libraries(module: str) -> None:
    # The check only means something where torch is installed, as in the dev environment.
    assert importlib.util.find_spec("torch") is not None, "dev environment must have torch"
    heavy = ("torch", "sklearn", "cvxpy", "control", "stable_baselines3")
    code = f"import sys, {module}; print(','.join(m for m in {heavy!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_import_envs_registers_without_loading_any_simulator() -> None:
    simulators = ("torch", "highway_env", "libsumo", "traci", "mujoco", "Box2D", "pygame")
    code = (
        "import sys, gymnasium, envs; "
        "assert 'icct/Ring-v0' in gymnasium.registry; "
        f"print(','.join(m for m in {simulators!r} if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
