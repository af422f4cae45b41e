"""The SAC settings of the recipe study reach the agent they describe."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from icct.recipe import TrainConfig
from icct.train import TrainError, load_agent, train_run, tree_of
from icct.train.callbacks import EvaluationCallback
from icct.train.runs import make_agent

PENDULUM = "InvertedPendulum-v5"


def test_leaf_and_node_learning_rates_scale_their_groups_only_during_a_step() -> None:
    agent = make_agent(TrainConfig(PENDULUM, learning_rate=1e-3, leaf_lr=1e-2, node_lr=1e-4))
    actor = agent.actor
    before = {n: p.detach().clone() for n, p in actor.named_parameters()}
    for p in actor.parameters():
        p.grad = torch.ones_like(p)
    actor.optimizer.step()  # Adam's first step moves each value by its group's lr
    for name, p in actor.named_parameters():
        moved = (before[name] - p.detach()).abs()
        short = name.rsplit(".", 1)[-1]
        want = 1e-4 if short in ("node_weight", "comparator", "alpha", "leaf_selector") else 1e-2
        torch.testing.assert_close(moved, torch.full_like(moved, want), rtol=1e-3, atol=0)
    assert {g["lr"] for g in actor.optimizer.param_groups} == {1e-3}  # as SB3 set it


def test_tree_settings_reach_the_tree_and_the_critic() -> None:
    agent = make_agent(
        TrainConfig(
            PENDULUM,
            alpha_init=4.0,
            argmax_tau=0.5,
            credit="all",
            log_std="shared",
            critic=(32, 16),
            gradient_steps=3,
            ent_coef_init=0.2,
            target_entropy=-2.0,
        )
    )
    tree = tree_of(agent)
    assert torch.all(tree.alpha == 4.0) and tree.tau == 0.5 and tree.credit == "all"
    assert agent.actor.leaf_log_std.shape == (1, 1)
    sizes = [m.out_features for m in agent.critic.qf0 if isinstance(m, torch.nn.Linear)]
    assert sizes == [32, 16, 1]
    assert agent.gradient_steps == 3 and agent.target_entropy == -2.0
    assert abs(float(agent.log_ent_coef.detach().exp()) - 0.2) < 1e-6


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"credit": "some"}, "credit"),
        ({"log_std": "state"}, "log_std"),
        ({"leaf_lr": 0.0}, "leaf_lr"),
        ({"critic": ()}, "critic"),
        ({"gradient_steps": 0}, "gradient_steps"),
        ({"actor": "cnn"}, "actor"),
    ],
)
def test_bad_settings_are_named(change: dict, message: str) -> None:
    with pytest.raises(TrainError, match=message):
        TrainConfig(PENDULUM, **change).check()


def test_an_mlp_actor_run_has_no_tree(tmp_path: Path) -> None:
    summary = train_run(
        TrainConfig(
            PENDULUM,
            actor="mlp",
            steps=200,
            learning_starts=100,
            batch_size=16,
            eval_every=200,
            eval_episodes=1,
            critic=(16,),
        ),
        tmp_path / "mlp",
        stream=None,
    )
    assert set(summary["final"]) == {"torch_float32"}
    assert (tmp_path / "mlp" / "model.zip").is_file()
    assert not (tmp_path / "mlp" / "policy.json").exists()


def test_median_splits_halve_the_states_at_every_node() -> None:
    import numpy as np

    from icct.models import ICCT
    from icct.train.callbacks import median_splits
    from tests.support.models_helpers import randomize_signs

    tree = ICCT(4, 1, 8, 2, dtype=torch.float64)
    randomize_signs(tree, seed=3)
    X = np.random.default_rng(0).normal(size=(4096, 4)) * [0.5, 0.05, 2.0, 1.0] + 3.0
    median_splits(tree, X)
    counts = np.bincount(tree.leaf_index(torch.as_tensor(X)).numpy() - tree.n_nodes, minlength=8)
    assert np.all(np.abs(counts - 512) <= 2)  # halved three times (ties at a median: +-1)


def test_median_split_init_runs_once_after_the_random_steps(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from icct.train import callbacks

    calls = []
    monkeypatch.setattr(callbacks, "median_splits", lambda tree, X: calls.append(X.shape))
    train_run(
        TrainConfig(
            PENDULUM,
            steps=150,
            learning_starts=100,
            batch_size=16,
            eval_every=150,
            eval_episodes=1,
            split_init="median",
            critic=(16,),
        ),
        tmp_path / "run",
        stream=None,
    )
    assert calls == [(100, 4)]


def test_keep_best_restores_the_best_validated_parameters(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    saved: dict[int, dict[str, torch.Tensor]] = {}
    original = EvaluationCallback.evaluate

    def evaluate(self: EvaluationCallback) -> None:
        original(self)
        state = self.model.policy.state_dict()
        saved[int(self.num_timesteps)] = {k: v.detach().clone() for k, v in state.items()}

    monkeypatch.setattr(EvaluationCallback, "evaluate", evaluate)
    summary = train_run(
        TrainConfig(
            PENDULUM,
            steps=400,
            learning_starts=50,
            batch_size=16,
            eval_every=100,
            keep_best=True,
            critic=(16,),
            leaf_lr=5e-2,
        ),
        tmp_path / "run",
        stream=None,
    )
    means = [(e["mean"], e["step"]) for e in summary["evaluations"]]
    best_step = max(means)[1]  # ties: the later step
    assert summary["kept_step"] == best_step
    agent, _ = load_agent(tmp_path / "run")
    for k, v in agent.actor.state_dict().items():
        assert torch.equal(v, saved[best_step]["actor." + k]), k


def test_training_stops_at_the_first_validation_reaching_stop_return(tmp_path: Path) -> None:
    summary = train_run(
        TrainConfig(
            PENDULUM,
            steps=1000,
            learning_starts=50,
            batch_size=16,
            eval_every=100,
            critic=(16,),
            stop_return=1.0,
        ),
        tmp_path / "run",
        stream=None,
    )
    assert summary["steps_trained"] == 100 == summary["kept_step"]
    assert [e["step"] for e in summary["evaluations"]] == [100]
