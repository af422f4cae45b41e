"""icct closed-loop: the documented JSON form (an invariant over the named states), the
picture, exact trajectory numbers, and exit 2 with one line for every bad request."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from icct.cli import main
from icct.ir import load
from verify.plants import load_plant

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
CAR = str(EXAMPLES / "car_following.json")
CAR_PLANT = str(EXAMPLES / "car_following_plant.toml")
PENDULUM = str(EXAMPLES / "inverted_pendulum.json")
INIT = "gap=15:25,relative_speed=-2:2"


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_forever_json_carries_the_invariant_over_the_states(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, out, _ = run(
        capsys,
        "closed-loop",
        CAR,
        CAR_PLANT,
        "--init",
        INIT,
        "--safe",
        "gap >= 5 and gap <= 100",
        "--horizon",
        "inf",
        "--json",
    )
    doc = json.loads(out)
    assert code == 0 and doc["status"] == "safe" and doc["horizon"] is None
    assert doc["state"] == ["gap", "relative_speed"]
    A, b = np.array(doc["invariant"]["A"]), np.array(doc["invariant"]["b"])
    assert A.shape == (len(b), 2)
    plant = load_plant(CAR_PLANT).bind(load(CAR))
    policy = load(CAR)
    rng = np.random.default_rng(0)
    X = rng.uniform([5, -5], [30, 5], (20000, 2))
    X = X[(b >= X @ A.T).all(axis=1)]
    nxt = plant.simulate_many(policy, X, 1)[:, 1]  # the invariant holds one step on
    assert (b + 1e-9 >= nxt @ A.T).all()


def test_bounded_json_and_picture(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "loop.png"
    code, out, _ = run(
        capsys,
        "closed-loop",
        CAR,
        CAR_PLANT,
        "--init",
        INIT,
        "--safe",
        "gap >= 5",
        "--horizon",
        "20",
        "--json",
        "--plot",
        str(png),
    )
    doc = json.loads(out)
    assert code == 0 and doc["status"] == "safe" and doc["method"].startswith("polytopes")
    assert [s["step"] for s in doc["steps"]] == list(range(1, 21))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_unsafe_text_prints_exact_doubles(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(
        capsys,
        "closed-loop",
        CAR,
        CAR_PLANT,
        "--init",
        INIT,
        "--safe",
        "gap >= 9.7",
        "--horizon",
        "80",
    )
    assert code == 1 and out.startswith("unsafe")
    rows = [
        line.split(":", 1)[1]
        for line in out.splitlines()
        if line.strip()[:1].isdigit() and ":" in line
    ]
    x0 = [float(v) for v in rows[0].split(",")]
    policy, plant = load(CAR), load_plant(CAR_PLANT).bind(load(CAR))
    traj = plant.simulate(policy, x0, len(rows) - 1)
    last = [float(v) for v in rows[-1].split(",")]
    assert traj[-1].tolist() == last  # the printed numbers read back as the same doubles
    assert last[0] < 9.7


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (
            ["--horizon", "inf", "--method", "bmc", "--safe", "gap >= 5 and gap <= 100"],
            "needs method polytopes",
        ),
        (
            ["--horizon", "100000000000", "--method", "intervals", "--safe", "gap >= 5"],
            "between 0 and",
        ),
        (["--horizon", "5", "--safe", "force <= 3"], "unknown name 'force'"),
        (
            ["--horizon", "5", "--safe", "gap >= 5", "--init", "gap=25:15,relative_speed=0:1"],
            "low 25 > high 15",
        ),
        (["--horizon", "5", "--safe", "gap >= 5", "--plot-states", "gap,gap"], "two different"),
        (["--horizon", "5", "--safe", "gap >= 5", "--timeout", "-1"], "above 0"),
        (["--horizon", "-3", "--safe", "gap >= 5"], "whole number"),
    ],
)
def test_bad_requests_exit_2_with_one_line(
    argv: list[str], words: str, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["closed-loop", CAR, CAR_PLANT, "--init", INIT, *argv]
    if "--init" in argv:
        args = ["closed-loop", CAR, CAR_PLANT, *argv]
    code, err = _exit(capsys, *args)
    assert code == 2, err
    assert words in err and err.count("\n") == 1, err
    assert "out_" not in err  # no internal names


def test_forever_needs_a_bounded_safe_set(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Without domain bounds the safe set must bound every state (an invariant polytope
    must fit in it)."""
    from icct.ir import Input, dump

    policy = load(CAR)
    free = policy.replace(inputs=tuple(Input(i.name, i.unit) for i in policy.inputs))
    path = tmp_path / "free.json"
    dump(free, path)
    code, err = _exit(
        capsys,
        "closed-loop",
        str(path),
        CAR_PLANT,
        "--init",
        INIT,
        "--safe",
        "gap >= 5 and relative_speed <= 3",
        "--horizon",
        "inf",
    )
    assert code == 2 and "gap is unbounded above" in err, err


def _exit(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str]:
    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = int(exc.code or 0)
    _, err = capsys.readouterr()
    return code, err


def test_bad_plant_files_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\x00\x01\xff\xfe plant")
    huge = tmp_path / "huge.toml"
    huge.write_text(
        'state = ["gap", "relative_speed"]\ncontrols = ["accel"]\ncontinuous = true\n'
        "dt = 0.1\nA = [[1e308, 1.0], [0.0, 0.0]]\nB = [[0.0], [-1.0]]\n"
    )
    wrong = tmp_path / "wrong.toml"
    wrong.write_text(
        'state = ["a", "b", "c"]\nA = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]\n'
        "B = [[0.0], [0.0], [1.0]]\n"
    )
    for path, words in ((binary, "not a text file"), (huge, "1e100"), (wrong, "do not match")):
        code, err = _exit(
            capsys,
            "closed-loop",
            CAR,
            str(path),
            "--init",
            "gap=15:25,relative_speed=-2:2",
            "--safe",
            "gap >= 5",
            "--horizon",
            "5",
        )
        if path is wrong:
            code, err = _exit(
                capsys,
                "closed-loop",
                CAR,
                str(path),
                "--init",
                "a=0:1,b=0:1,c=0:1",
                "--safe",
                "a >= -5",
                "--horizon",
                "5",
            )
        assert code == 2 and err.startswith("icct: error:") and err.count("\n") == 1, err
        assert words in err, err


def test_a_short_timeout_answers_in_time(capsys: pytest.CaptureFixture[str]) -> None:
    import time

    t = time.perf_counter()
    code, out, _ = run(
        capsys,
        "closed-loop",
        PENDULUM,
        str(EXAMPLES / "cartpole_plant.toml"),
        "--init",
        "cart_position=-0.05:0.05,pole_angle=-0.02:0.02,"
        "cart_velocity=-0.05:0.05,pole_angular_velocity=-0.05:0.05",
        "--safe",
        "-0.2 <= pole_angle <= 0.2",
        "--horizon",
        "100",
        "--timeout",
        "2",
        "--json",
    )
    assert time.perf_counter() - t < 8
    doc = json.loads(out)
    assert code == 3 and doc["status"] == "unknown" and "timeout" in doc["reason"]
