"""Plant models: discretization, least-squares identification, PLANT.toml errors; the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.linalg

from icct.cli import main
from icct.ir import load
from verify.plants import PlantError, from_statespace, identify, load_plant

PEND = ["examples/inverted_pendulum.json", "examples/cartpole_plant.toml"]
INIT = (
    "cart_position=-0.05:0.05,pole_angle=-0.02:0.02,cart_velocity=-0.05:0.05,"
    "pole_angular_velocity=-0.05:0.05"
)


def test_continuous_model_is_discretized_with_zero_order_hold() -> None:
    plant = load_plant("examples/cartpole_plant.toml")
    Ac = np.zeros((4, 4))
    Ac[0, 2] = Ac[1, 3] = 1.0
    Ac[2, 1], Ac[3, 1] = -0.7170731707317074, 15.775609756097563
    Bc = np.array([[0.0], [0.0], [0.975609756097561], [-1.4634146341463414]])
    M = scipy.linalg.expm(np.block([[Ac, Bc], [np.zeros((1, 5))]]) * 0.02)
    np.testing.assert_allclose(plant.A, M[:4, :4], atol=1e-12)
    np.testing.assert_allclose(plant.B, M[:4, 4:], atol=1e-12)
    assert plant.dt == 0.02 and plant.observations == plant.state


def test_affine_term_is_discretized_too() -> None:
    sys = control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]])
    plant = from_statespace(sys, ["x"], dt=0.5, c=[2.0])
    assert plant.c[0] == pytest.approx(1.0) and plant.A[0, 0] == pytest.approx(1.0)


def test_identify_recovers_a_plant_and_reports_the_fit_error() -> None:
    rng = np.random.default_rng(0)
    A, B, c = np.array([[0.9, 0.2], [-0.1, 0.8]]), np.array([[0.0], [0.3]]), np.array([0.1, 0])
    X, U = rng.normal(size=(200, 2)), rng.normal(size=(200, 1))
    Y = X @ A.T + U @ B.T + c
    exact = identify(X, U, Y, ["a", "b"])
    np.testing.assert_allclose(exact.A, A, atol=1e-10)
    np.testing.assert_allclose(exact.B, B, atol=1e-10)
    assert exact.fit_error is not None and exact.fit_error < 1e-10
    noisy = identify(X, U, Y + 0.01 * rng.normal(size=Y.shape), ["a", "b"])
    assert 0.005 < noisy.fit_error < 0.1  # type: ignore[operator]
    with pytest.raises(PlantError, match="cannot determine"):
        identify(X[:3], U[:3], Y[:3], ["a", "b"])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("state = ['a']\nA = [[1.0]]\n", "missing key 'B'"),
        ("state = ['a']\nA = [[1.0, 2.0]]\nB = [[1.0]]\n", "A must be a 1 x 1 matrix"),
        ("state = ['a']\nA = [[1.0]]\nB = [[1.0]]\nc = [1, 2]\n", "c must be a list of 1"),
        ("state = ['a']\nA = [['x']]\nB = [[1.0]]\n", r"A\[0\]\[0\] must be a finite number"),
        ("state = ['a']\nA = [[1.0]]\nB = [[1.0]]\ncontinuous = true\n", "needs dt"),
        ("state = ['a']\nA = [[1.0]]\nB = [[1.0]]\ndt = -1\n", "dt must be a positive"),
        ("state = ['a', 'a']\nA = [[1.0, 0], [0, 1]]\nB = [[1.0], [0]]\n", "repeated name"),
        ("state = ['a']\nA = [[1.0]]\nB = [[1.0]]\nspeed = 3\n", "unknown key 'speed'"),
        ("state = [\n", "not valid TOML"),
    ],
)
def test_plant_file_errors_name_the_problem(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "plant.toml"
    path.write_text(text)
    with pytest.raises(PlantError, match=message) as info:
        load_plant(path)
    assert str(path) in str(info.value)


def test_bind_checks_names_against_the_policy() -> None:
    policy = load(PEND[0])
    plant = load_plant("examples/car_following_plant.toml")
    with pytest.raises(PlantError, match="do not match"):
        plant.bind(policy)


def test_cli_exit_codes(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code = main(
        [
            "closed-loop",
            *PEND,
            "--init",
            INIT,
            "--safe",
            "-0.2 <= pole_angle <= 0.2",
            "--horizon",
            "5",
            "--json",
        ]
    )
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["status"] == "safe" and out["trajectory"] is None
    assert set(out) >= {"status", "method", "trajectory", "seconds"}
    code = main(
        [
            "closed-loop",
            *PEND,
            "--init",
            INIT,
            "--safe",
            "-0.01 <= pole_angle <= 0.01",
            "--horizon",
            "10",
            "--json",
        ]
    )
    out = json.loads(capsys.readouterr().out)
    assert code == 1 and out["status"] == "unsafe"
    policy, plant = load(PEND[0]), load_plant(PEND[1]).bind(load(PEND[0]))
    traj = np.array(out["trajectory"])
    np.testing.assert_array_equal(plant.simulate(policy, traj[0], len(traj) - 1), traj)
    code = main(
        [
            "closed-loop",
            "examples/car_following.json",
            "examples/car_following_plant.toml",
            "--init",
            "gap=8:15,relative_speed=-2:2",
            "--safe",
            "gap >= 2",
            "--horizon",
            "30",
            "--method",
            "intervals",
        ]
    )
    assert code == 3 and "unknown" in capsys.readouterr().out
    bad = tmp_path / "bad.toml"
    bad.write_text("state = ['x']\n")
    for argv in (
        ["--init", INIT, "--safe", "pole_angle <= 1", "--horizon", "-1"],
        ["--init", "pole_angle=0:1", "--safe", "pole_angle <= 1", "--horizon", "2"],
        ["--init", INIT, "--safe", "pole_angel <= 1", "--horizon", "2"],
        ["--init", INIT, "--safe", "force <= 1", "--horizon", "2"],
    ):
        assert main(["closed-loop", *PEND, *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("icct: error: ")
    assert (
        main(
            ["closed-loop", PEND[0], str(bad), "--init", INIT, "--safe", "x <= 1", "--horizon", "2"]
        )
        == 2
    )
    assert "missing key 'A'" in capsys.readouterr().err
