"""SB3 integration: the deployed action of the trained agent is the IR's deployed output,
runs save and load, a tiny training run goes through the CLI end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO, SAC

from icct.cli import main
from icct.ir import evaluate, load
from icct.train import (
    TrainConfig,
    TrainError,
    export_agent,
    make_env,
    make_ppo,
    make_sac,
    rollout,
    train_run,
    tree_of,
)
from tests.support.models_helpers import near_threshold, randomize_signs

PENDULUM = "InvertedPendulum-v5"


def _states(rows: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).normal(scale=[0.5, 0.1, 2.0, 2.0], size=(rows, 4))


def test_sac_deterministic_action_is_the_ir_deployed_output() -> None:
    agent = make_sac(make_env(PENDULUM), leaves=4, features=2, seed=0)
    randomize_signs(tree_of(agent), seed=1)
    policy = export_agent(agent, PENDULUM)
    assert policy.input_names[1] == "pole_angle" and policy.output_names == ("force",)
    transform = policy.outputs[0].transform
    assert (transform.kind, transform.low, transform.high) == ("tanh_affine", -3.0, 3.0)
    x = _states(3000, seed=2)
    action, _ = agent.predict(x.astype(np.float32), deterministic=True)
    far = ~near_threshold(policy, x)
    np.testing.assert_allclose(action[far], evaluate(policy, x)[far], rtol=0, atol=1e-5)


def test_ppo_deterministic_action_is_the_ir_action() -> None:
    agent = make_ppo(make_env("CartPole-v1"), leaves=8, seed=0)
    randomize_signs(tree_of(agent), seed=3)
    policy = export_agent(agent, "CartPole-v1")
    assert policy.actions == ("push_left", "push_right")
    x = np.random.default_rng(4).normal(size=(3000, 4))
    action, _ = agent.predict(x.astype(np.float32), deterministic=True)
    far = ~near_threshold(policy, x)
    assert np.array_equal(action[far], evaluate(policy, x)[far])


def test_saved_agent_loads_with_its_tree(tmp_path: Path) -> None:
    agent = make_sac(make_env(PENDULUM), leaves=2, features=1, seed=5, tree_kwargs={"l1": 0.0})
    agent.save(tmp_path / "m.zip")
    again = SAC.load(tmp_path / "m.zip", device="cpu")
    assert export_agent(again, PENDULUM) == export_agent(agent, PENDULUM)
    ppo = make_ppo(make_env("CartPole-v1"), leaves=2, seed=6)
    ppo.save(tmp_path / "p.zip")
    assert export_agent(PPO.load(tmp_path / "p.zip", device="cpu"), "CartPole-v1") == export_agent(
        ppo, "CartPole-v1"
    )


def test_l1_sparse_actor_trains() -> None:
    torch.manual_seed(7)
    agent = make_sac(
        make_env(PENDULUM),
        leaves=2,
        features=None,
        seed=7,
        tree_kwargs={"l1": 1.0},
        learning_starts=50,
        batch_size=16,
    )
    before = tree_of(agent).leaf_weight.detach().clone()
    agent.learn(total_timesteps=80)
    assert not torch.equal(before, tree_of(agent).leaf_weight.detach())


def test_tiny_training_run_through_the_cli(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    status = main(
        [
            "train",
            "--env",
            PENDULUM,
            "--leaves",
            "4",
            "--features",
            "2",
            "--steps",
            "300",
            "--learning-starts",
            "150",
            "--batch-size",
            "32",
            "--eval-every",
            "150",
            "--eval-episodes",
            "2",
            "--quiet",
            "--json",
            "-o",
            str(run),
        ]
    )
    assert status == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["torch_returns"] == summary["ir_returns"]
    for name in (
        "model.zip",
        "policy.json",
        "evaluations.json",
        "learning_curve.png",
        "config.json",
    ):
        assert (run / name).stat().st_size > 0, name
    evaluations = json.loads((run / "evaluations.json").read_text())
    assert [e["step"] for e in evaluations["evaluations"]] == [150, 300]
    assert (run / "learning_curve.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["export", str(run), "-o", str(tmp_path / "p.json")]) == 0
    assert (tmp_path / "p.json").read_text() == (run / "policy.json").read_text()
    policy = load(run / "policy.json")
    assert rollout(policy, PENDULUM, 2, seed=10_000) == summary["ir_returns"]
    capsys.readouterr()
    assert (
        main(["rollout", str(run / "policy.json"), "--env", PENDULUM, "--episodes", "1", "--json"])
        == 0
    )
    assert json.loads(capsys.readouterr().out)["returns"][0] > 0
    # the same directory is not overwritten
    assert main(["train", "--env", PENDULUM, "--steps", "10", "-o", str(run)]) == 2


def test_tiny_ppo_run(tmp_path: Path) -> None:
    summary = train_run(
        TrainConfig(
            "CartPole-v1",
            algo="ppo",
            leaves=4,
            steps=128,
            eval_every=128,
            eval_episodes=1,
            batch_size=32,
        ),
        tmp_path / "ppo",
        stream=None,
    )
    assert summary["final"]["torch"] == summary["final"]["ir"]
    assert load(tmp_path / "ppo" / "policy.json").actions == ("push_left", "push_right")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["train", "--env", "NoSuchEnv-v9", "-o", "{tmp}/a"], "unknown environment"),
        (["train", "--env", PENDULUM, "--leaves", "6", "-o", "{tmp}/a"], "power of two"),
        (["train", "--env", PENDULUM, "--features", "9", "-o", "{tmp}/a"], "exceeds"),
        (["train", "--env", "CartPole-v1", "-o", "{tmp}/a"], "continuous"),
        (["train", "--env", PENDULUM, "--features", "x", "-o", "{tmp}/a"], "'all'"),
        (["export", "{tmp}"], "not a run directory"),
        (["rollout", "examples/inverted_pendulum.json", "--env", "CartPole-v1"], "action space"),
    ],
)
def test_bad_input_is_a_usage_error(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([a.replace("{tmp}", str(tmp_path)) for a in argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("icct: error:") and message in err and err.count("\n") == 1


def test_episodes_must_be_positive() -> None:
    with pytest.raises(TrainError, match="at least 1"):
        rollout(load("examples/inverted_pendulum.json"), PENDULUM, 0)
