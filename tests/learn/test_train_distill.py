"""icct distill: DAgger into ICCT/IDCT from function and SB3 experts, with tiny budgets."""

from __future__ import annotations

import base64
import json
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3 import DQN, PPO, SAC

from icct.cli import main
from icct.ir import ConstantLeaf, LinearLeaf, evaluate, load
from icct.recipe import DistillConfig
from icct.train import make_env
from icct.train.distill import (
    Dataset,
    _candidate,
    _ir_act,
    check_distill,
    collect,
    dagger,
    distill_run,
)
from icct.train.experts import load_expert
from icct.train.runs import export_run
from tests.support import distill_experts

PENDULUM = "icct/InvertedPendulum-v5"
TINY = {"samples": 300, "epochs": 2, "validation_episodes": 1, "eval_episodes": 1}


def test_a_representable_linear_expert_is_recovered_to_1e_6(tmp_path: Path) -> None:
    config = DistillConfig(
        PENDULUM, "tests.support.distill_experts:linear", leaves=1, features=2, iterations=1, **TINY
    )
    summary = distill_run(config, tmp_path / "run", stream=None)
    policy = load(tmp_path / "run" / "policy.json")
    (leaf,) = [n for n in policy.nodes if isinstance(n, LinearLeaf)]
    (out,) = leaf.outputs
    gains = {policy.inputs[t.feature].name: t.coef for t in out.terms}
    assert gains.keys() == distill_experts.GAINS.keys()
    for name, coef in distill_experts.GAINS.items():
        assert abs(gains[name] - coef) < 1e-6
    assert abs(out.bias - distill_experts.BIAS) < 1e-6
    x = np.random.default_rng(0).normal(scale=[0.5, 0.1, 1.0, 1.0], size=(500, 4))
    want = np.array([distill_experts.linear(row) for row in x])
    np.testing.assert_allclose(evaluate(policy, x), want, atol=1e-6, rtol=0)
    final = summary["final"]
    assert final["ir"] == final["expert"] == final["torch"] and final["kept"] == 1.0
    assert export_run(tmp_path / "run") == policy  # the run directory is a training run's


def test_each_dagger_round_adds_the_states_the_tree_visited() -> None:
    config = DistillConfig(
        PENDULUM, "tests.support.distill_experts:linear", leaves=2, features=1, iterations=2, **TINY
    )
    env, task, expert = check_distill(config, Path("/nonexistent/run"))
    rounds, data = dagger(expert, env, task, config)
    assert [r.record["samples"] for r in rounds] == [300, 600, 900]
    assert len(data.X) == 900
    # Replaying round 0's tree from where the expert's episodes stopped gives rows 300-600,
    # labelled by the expert.
    _, expert_episodes = collect(env, lambda o: expert.act(o[None])[0], 300, 100_000)
    visited, _ = collect(env, _ir_act(rounds[0].policy, task), 300, 100_000 + expert_episodes)
    np.testing.assert_array_equal(data.X[300:600], visited)
    np.testing.assert_array_equal(data.A[300:600], expert.act(visited))


def test_restarts_keep_each_rounds_best_validated_fit() -> None:
    config = DistillConfig(
        PENDULUM,
        "tests.support.distill_experts:linear",
        leaves=2,
        features=1,
        iterations=1,
        restarts=3,
        **TINY,
    )
    env, task, expert = check_distill(config, Path("/nonexistent/run"))
    rounds, data = dagger(expert, env, task, config)
    for it, kept in enumerate(rounds):
        means = kept.record["restart_means"]
        assert len(means) == 3 and kept.record["mean"] == max(means)
        restart = means.index(max(means))  # ties: the first
        n = kept.record["samples"]  # the data the round was fit on
        head = Dataset(data.X[:n], data.A[:n], data.W[:n])
        again = _candidate(task, head, config, it, restart)
        assert again.record["mean"] == kept.record["mean"]
        assert again.policy == kept.policy


def test_an_idct_is_distilled_from_a_discrete_expert(tmp_path: Path) -> None:
    config = DistillConfig(
        "CartPole-v1",
        "tests.support.distill_experts:pole_velocity_sign",
        leaves=2,
        iterations=1,
        **{**TINY, "samples": 500},
    )
    summary = distill_run(config, tmp_path / "run", stream=None)
    policy = load(tmp_path / "run" / "policy.json")
    assert policy.actions == ("push_left", "push_right")
    x = np.random.default_rng(1).normal(scale=[1.0, 1.0, 0.1, 1.0], size=(2000, 4))
    want = (x[:, 3] > 0).astype(int)
    assert np.mean(evaluate(policy, x) == want) > 0.97
    assert summary["config"]["algo"] == "ppo" and not summary["viper_weights"]


def test_a_dqn_expert_is_read_and_weighted_as_viper(tmp_path: Path) -> None:
    dqn = DQN(
        "MlpPolicy",
        make_env("CartPole-v1"),
        learning_starts=50,
        seed=0,
        policy_kwargs={"net_arch": [16]},
        device="cpu",
    )
    dqn.learn(100)
    dqn.save(tmp_path / "dqn.zip")
    expert = load_expert(str(tmp_path / "dqn.zip"), make_env("CartPole-v1"))
    x = np.random.default_rng(2).normal(size=(50, 4))
    assert np.array_equal(expert.act(x), dqn.predict(x.astype(np.float32), deterministic=True)[0])
    q = expert.q_values(x)
    assert q.shape == (50, 2)
    summary = distill_run(
        DistillConfig("CartPole-v1", str(tmp_path / "dqn.zip"), leaves=2, iterations=0, **TINY),
        tmp_path / "run",
        stream=None,
    )
    assert summary["viper_weights"] and "DQN" in summary["expert"]


@pytest.mark.parametrize("algo", ["sac", "ppo"])
def test_sb3_experts_act_as_their_predict(tmp_path: Path, algo: str) -> None:
    env = make_env(PENDULUM)
    model = (
        SAC("MlpPolicy", env, seed=0, policy_kwargs={"net_arch": [8]}, device="cpu")
        if algo == "sac"
        else PPO(
            "MlpPolicy",
            env,
            seed=0,
            device="cpu",
            policy_kwargs={"net_arch": [8], "activation_fn": torch.nn.Tanh},
        )
    )
    model.save(tmp_path / "m.zip")
    expert = load_expert(str(tmp_path / "m.zip"), env)
    x = np.random.default_rng(3).normal(scale=0.1, size=(20, 4))
    np.testing.assert_array_equal(
        expert.act(x), model.predict(x.astype(np.float32), deterministic=True)[0]
    )


class _Marker:
    """Unpickling this creates a file: the proof that a pickle inside the file ran."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self) -> tuple[object, tuple[str, str]]:
        return (open, (self.path, "w"))


def test_a_model_file_is_read_without_unpickling_it(tmp_path: Path) -> None:
    model = SAC(
        "MlpPolicy", make_env(PENDULUM), seed=0, policy_kwargs={"net_arch": [8]}, device="cpu"
    )
    model.save(tmp_path / "m.zip")
    marker = tmp_path / "unpickled"
    payload = base64.b64encode(pickle.dumps(_Marker(str(marker)))).decode()
    with (
        zipfile.ZipFile(tmp_path / "m.zip") as src,
        zipfile.ZipFile(tmp_path / "trap.zip", "w") as dst,
    ):
        for name in src.namelist():
            raw = src.read(name)
            if name == "data":
                data = json.loads(raw)
                for value in data.values():
                    if isinstance(value, dict) and ":serialized:" in value:
                        value[":serialized:"] = payload
                raw = json.dumps(data).encode()
            dst.writestr(name, raw)
    expert = load_expert(str(tmp_path / "trap.zip"), make_env(PENDULUM))
    assert expert.act(np.zeros((1, 4))).shape == (1, 1)
    assert not marker.exists()
    # SB3's own load does unpickle it (so the trap is real); what it unpickled then breaks
    # its set-up.
    with pytest.raises(Exception):  # noqa: B017
        SAC.load(tmp_path / "trap.zip", device="cpu")
    assert marker.exists()


def _bad_zip(tmp: Path) -> str:
    with zipfile.ZipFile(tmp / "other.zip", "w") as z:
        z.writestr("readme.txt", "not a model")
    return str(tmp / "other.zip")


def _cartpole_dqn(tmp: Path) -> str:
    DQN("MlpPolicy", make_env("CartPole-v1"), policy_kwargs={"net_arch": [8]}, device="cpu").save(
        tmp / "dqn.zip"
    )
    return str(tmp / "dqn.zip")


@pytest.mark.parametrize(
    ("make_expert", "env", "message"),
    [
        (lambda t: str(t / "notes.txt"), PENDULUM, "not a stable-baselines3 model"),
        (_bad_zip, PENDULUM, "not a stable-baselines3 model"),
        (lambda t: str(t / "missing.zip"), PENDULUM, "neither a file"),
        (_cartpole_dqn, "icct/LunarLanderContinuous-v3", "observations of shape"),
        (_cartpole_dqn, PENDULUM, "acts in Discrete(2)"),
        (lambda t: "no_such_module_xyz:act", PENDULUM, "cannot import"),
        (lambda t: "tests.support.distill_experts:nothing", PENDULUM, "has no"),
        (lambda t: "tests.support.distill_experts:not_callable", PENDULUM, "not callable"),
        (lambda t: "tests.support.distill_experts:wrong_shape", PENDULUM, "shape (3,)"),
        (lambda t: "tests.support.distill_experts:fails", PENDULUM, "always fails"),
        (lambda t: "tests.support.distill_experts:linear", "CartPole-v1", "action index"),
    ],
)
def test_bad_experts_exit_2_and_write_nothing(
    make_expert, env: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "notes.txt").write_text("hello")
    expert = make_expert(tmp_path)
    out = tmp_path / "run"
    assert main(["distill", expert, "--env", env, "--quiet", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("icct: error:") and message in err and err.count("\n") == 1, err
    assert not out.exists()


def test_distill_through_the_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert (
        main(
            [
                "distill",
                "tests.support.distill_experts:linear",
                "--env",
                PENDULUM,
                "--leaves",
                "2",
                "--iterations",
                "1",
                "--samples",
                "300",
                "--epochs",
                "1",
                "--validation-episodes",
                "1",
                "--eval-episodes",
                "2",
                "--quiet",
                "--json",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert len(summary["expert_returns"]) == len(summary["ir_returns"]) == 2
    saved = json.loads((out / "evaluations.json").read_text())
    assert saved["final"]["expert"] == summary["expert_returns"]
    assert saved["final"]["ir"] == summary["ir_returns"]
    for name in ("model.zip", "policy.json", "config.json", "learning_curve.png"):
        assert (out / name).stat().st_size > 0
    assert (
        main(["distill", "tests.support.distill_experts:linear", "--env", PENDULUM, "-o", str(out)])
        == 2
    )  # an existing run is not overwritten


def test_static_leaves_fit_the_expert_mean() -> None:
    config = DistillConfig(
        PENDULUM, "tests.support.distill_experts:linear", leaves=1, features=0, iterations=0, **TINY
    )
    env, task, expert = check_distill(config, Path("/nonexistent/run"))
    rounds, data = dagger(expert, env, task, config)
    (leaf,) = [n for n in rounds[0].policy.nodes if isinstance(n, ConstantLeaf)]
    residual = np.mean((evaluate(rounds[0].policy, data.X)[:, 0] - data.A[:, 0]) ** 2)
    for shift in (-0.05, 0.05):  # no constant does better (least squares polished)
        moved = 3 * np.tanh(leaf.values[0] + shift)
        assert residual <= np.mean((moved - data.A[:, 0]) ** 2)
