"""icct sweep's file checks: a bad SWEEP.toml (or a missing Ray) ends with one line and exit
status 2 before Ray starts and before anything is written; a good one crosses its lists."""

from __future__ import annotations

import builtins
import itertools
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from icct.cli import main
from icct.sweep import SweepError, parse_doc

ENV = "icct/InvertedPendulum-v5"
GOOD = f'env = "{ENV}"\nsteps = 200\nleaves = [2, 4]\nfeatures = [1, "all"]\nseeds = [0, 1]\n'


def sweep(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, *extra: str
) -> tuple[int, str, Path]:
    path = tmp_path / "sweep.toml"
    path.write_text(text)
    out = tmp_path / "out"
    code = main(["sweep", str(path), "-o", str(out), *extra])
    return code, capsys.readouterr().err, out


@pytest.fixture
def no_ray_start(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail the test if the sweep gets as far as running (Ray would start there)."""
    import icct.sweep.runner as runner

    def refuse(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("the sweep ran")

    monkeypatch.setattr(runner, "run_sweep", refuse)


BAD = {
    "unknown key": (GOOD + "leaf_count = 4\n", 'unknown key "leaf_count"'),
    "empty list": (GOOD.replace("seeds = [0, 1]", "seeds = []"), "seeds is an empty list"),
    "not a list": (GOOD.replace("seeds = [0, 1]", "seeds = 3"), "seeds must be a list"),
    "missing list": (GOOD.replace("seeds = [0, 1]\n", ""), "seeds is missing"),
    "unknown env": (GOOD.replace(ENV, "icct/NoSuchEnv-v0"), "unknown environment"),
    "missing env": (GOOD.replace(f'env = "{ENV}"\n', ""), "env is missing"),
    "wrong type": (GOOD.replace("steps = 200", 'steps = "200"'), "steps must be a whole"),
    "float steps": (GOOD.replace("steps = 200", "steps = 2e2"), "steps must be a whole"),
    "bool for a number": (GOOD + "l1 = true\n", "l1 must be a finite number"),
    "leaves not a power of two": (GOOD.replace("[2, 4]", "[3]"), "powers of two"),
    "negative seed": (GOOD.replace("[0, 1]", "[-1]"), "seeds must hold whole numbers"),
    "repeated seed": (GOOD.replace("[0, 1]", "[1, 1]"), "seeds repeats a value"),
    "bad features": (GOOD.replace('[1, "all"]', '["some"]'), "features must hold"),
    "unknown algo": (GOOD + 'algo = "dqn"\n', "algo must be one of"),
    "unknown kind": (GOOD + 'kind = "evolve"\n', "kind must be one of"),
    "leaves for an mlp": (GOOD + 'actor = "mlp"\n', "do not apply to actor = 'mlp'"),
    "features for ppo": (
        GOOD.replace(ENV, "CartPole-v1") + 'algo = "ppo"\n',
        "do not apply to algo = 'ppo'",
    ),
    "distill without expert": (GOOD.replace("steps = 200", 'kind = "distill"'), "needs expert"),
    "a training setting for distill": (
        GOOD + 'kind = "distill"\nexpert = "e.zip"\n',
        "unknown key \"steps\" for kind = 'distill'",
    ),
    "unknown dataset": (
        'kind = "pnt"\ndatasets = ["cities"]\nseeds = [0]\n',
        "datasets must hold lowdim, scheduling, taxi",
    ),
    "grid not tables": (GOOD + "grid = [1, 2]\n", "grid must be one or more"),
    "grid repeats": (GOOD + "[[grid]]\n[[grid]]\n", "grid 2 repeats a trial of grid 1"),
    "not TOML": ("env = \n", "is not valid TOML"),
    "bad value only the config knows": (
        GOOD + "learning_rate = -0.1\n",
        "learning_rate must be positive",
    ),
    "escapes in a key": (GOOD + '"\\u001b[2K" = 1\n', 'unknown key "\\u001b[2K"'),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_sweep_file_is_one_line_and_exit_2_before_ray(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], no_ray_start: None
) -> None:
    text, message = BAD[case]
    code, err, out = sweep(tmp_path, capsys, text)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("icct: error: "), err
    assert message in err and "\x1b" not in err
    assert not out.exists()


def test_cpus_and_address_together_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_ray_start: None
) -> None:
    code, err, out = sweep(tmp_path, capsys, GOOD, "--cpus", "2", "--address", "auto")
    assert code == 2 and "--cpus sets the CPUs of a local Ray" in err and not out.exists()


def test_without_ray_the_error_says_how_to_install_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    real_import = builtins.__import__

    def no_ray(name: str, *args: Any, **kwargs: Any) -> Any:
        if name == "ray" or name.startswith("ray."):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return real_import(name, *args, **kwargs)

    for mod in [m for m in sys.modules if m == "ray" or m.startswith("ray.")]:
        monkeypatch.delitem(sys.modules, mod)
    monkeypatch.setattr(builtins, "__import__", no_ray)
    code, err, out = sweep(tmp_path, capsys, GOOD)
    assert code == 2 and err.count("\n") == 1
    assert "pip install 'icct[sweep]'" in err and not out.exists()


def test_an_existing_directory_is_not_overwritten(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    path = tmp_path / "sweep.toml"
    path.write_text(GOOD)
    assert main(["sweep", str(path), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "already holds files" in err and sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    assert main(["sweep", str(path), "-o", str(out), "--resume"]) == 2
    assert "holds no sweep to resume" in capsys.readouterr().err


def test_the_parser_needs_neither_torch_nor_ray() -> None:
    code = (
        "import sys\nfrom icct.sweep import parse_doc\n"
        f"parse_doc({{'env': '{ENV}', 'leaves': [2], 'features': [1], 'seeds': [0]}})\n"
        "print(sorted(m for m in ('torch', 'ray') if m in sys.modules))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        cwd=Path(__file__).resolve().parents[2],
    )
    assert result.stdout.strip() == "[]"


@given(
    leaves=st.lists(st.sampled_from([1, 2, 4, 8, 16]), min_size=1, max_size=4, unique=True),
    features=st.lists(st.sampled_from([0, 1, 2, 3, "all"]), min_size=1, max_size=4, unique=True),
    seeds=st.lists(st.integers(0, 10_000), min_size=1, max_size=5, unique=True),
)
def test_the_lists_are_crossed_once_each(
    leaves: list[int], features: list[Any], seeds: list[int]
) -> None:
    trials = parse_doc({"env": ENV, "leaves": leaves, "features": features, "seeds": seeds})
    got = [(t.settings["leaves"], t.settings["features"], t.settings["seed"]) for t in trials]
    want = [
        (lv, None if f == "all" else f, s)
        for lv, f, s in itertools.product(leaves, features, seeds)
    ]
    assert got == want
    assert len({t.name for t in trials}) == len(trials)
    # one group per configuration, the seeds inside it
    assert len({t.group for t in trials}) == len(leaves) * len(features)


def test_grids_inherit_the_top_level_and_override_it() -> None:
    trials = parse_doc(
        {
            "env": ENV,
            "steps": 300,
            "seeds": [0, 1],
            "grid": [
                {"leaves": [4], "features": [2]},
                {"actor": "mlp", "steps": 500, "seeds": [7]},
                {"env": "CartPole-v1", "algo": "ppo", "leaves": [8]},
            ],
        }
    )
    assert [(t.kind, t.settings) for t in trials] == [
        ("train", {"env_id": ENV, "steps": 300, "leaves": 4, "features": 2, "seed": 0}),
        ("train", {"env_id": ENV, "steps": 300, "leaves": 4, "features": 2, "seed": 1}),
        ("train", {"env_id": ENV, "steps": 500, "actor": "mlp", "seed": 7}),
        ("train", {"env_id": "CartPole-v1", "steps": 300, "algo": "ppo", "leaves": 8, "seed": 0}),
        ("train", {"env_id": "CartPole-v1", "steps": 300, "algo": "ppo", "leaves": 8, "seed": 1}),
    ]


def test_a_setting_that_is_not_crossed_cannot_be_a_list() -> None:
    with pytest.raises(SweepError, match="steps must be a whole number"):
        parse_doc({"env": ENV, "steps": [100, 200], "leaves": [2], "features": [1], "seeds": [0]})


class _FakeRay:
    def __init__(self, error: Exception | None = None) -> None:
        self.calls: list[dict[str, Any]] = []
        self.error = error

    def init(self, **kwargs: Any) -> None:
        self.calls.append(kwargs)
        if self.error is not None:
            raise self.error


def test_ray_is_started_quietly_locally_or_on_the_given_cluster() -> None:
    from icct.sweep.runner import start_ray

    local, cluster = _FakeRay(), _FakeRay()
    start_ray(local, None, 3)
    start_ray(cluster, "ray://head:10001", None)
    for calls in (local.calls, cluster.calls):
        assert calls[0]["include_dashboard"] is False and calls[0]["log_to_driver"] is False
    assert local.calls[0]["address"] is None and local.calls[0]["num_cpus"] == 3
    assert cluster.calls[0]["address"] == "ray://head:10001"
    assert "num_cpus" not in cluster.calls[0]  # a cluster has its own


def test_an_unreachable_cluster_is_one_clear_error() -> None:
    from icct.sweep.runner import start_ray

    with pytest.raises(SweepError, match="cannot start the Ray cluster at 'ray://nowhere:1'"):
        start_ray(_FakeRay(ConnectionError("no\nroute")), "ray://nowhere:1", None)
