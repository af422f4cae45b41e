"""The float64 copy of a trained tree computes the IR bit for bit, except for inputs within
1e-9 of a threshold, and a run's final comparison uses it."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from stable_baselines3.common.base_class import BaseAlgorithm

from icct.ir import Policy, Split, evaluate, leaf_index
from icct.train import export_agent, make_env, make_ppo, make_sac, rollout, tree_of
from icct.train.double import BAND, Float64Tree, float64_returns, near_threshold
from tests.support.models_helpers import probe_inputs, randomize_signs

PENDULUM = "InvertedPendulum-v5"


def _scaled_inputs(policy: Policy, rows: int, seed: int) -> np.ndarray:
    """probe_inputs (half of them at or one ulp beside a threshold) plus wide inputs, so the
    leaves see large terms whose rounding would show a different order of additions."""
    x = probe_inputs(policy, rows, seed)
    x[rows // 2 :] *= np.random.default_rng(seed + 1).uniform(1, 1e3, size=(rows - rows // 2, 1))
    return x


def _same_bits(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a, b = np.ascontiguousarray(a, dtype=np.float64), np.ascontiguousarray(b, dtype=np.float64)
    return (a.view(np.int64) == b.view(np.int64)).reshape(len(a), -1).all(axis=1)


def _sac(env_id: str, leaves: int, features: int | None, seed: int) -> BaseAlgorithm:
    agent = make_sac(make_env(env_id), leaves=leaves, features=features, seed=seed)
    tree = tree_of(agent)
    randomize_signs(tree, seed=seed)
    with torch.no_grad():
        if features != 0:  # large coefficients: rounding shows the order of the additions
            tree.leaf_weight.normal_(std=10.0)
        if features is not None and features > 0:
            tree.leaf_selector.normal_()  # any feature can be picked, in any order
    return agent


@pytest.mark.parametrize(
    ("env_id", "leaves", "features"),
    [
        (PENDULUM, 4, 2),
        ("icct/LunarLanderContinuous-v3", 8, 3),
        (PENDULUM, 2, None),
        (PENDULUM, 8, 0),
    ],
)
def test_float64_copy_equals_the_ir_bit_for_bit_away_from_thresholds(
    env_id: str, leaves: int, features: int | None
) -> None:
    agent = _sac(env_id, leaves, features, seed=leaves)
    policy = export_agent(agent, env_id)
    x = _scaled_inputs(policy, 10_000, seed=3)
    double = Float64Tree(agent)
    near = near_threshold(policy, x)
    assert 0 < near.sum() < len(x)  # the band is exercised, and most inputs are outside it
    far = ~near
    assert _same_bits(double.leaf_values(x)[far], evaluate(policy, x, raw=True)[far]).all()
    assert _same_bits(double(x)[far], evaluate(policy, x)[far]).all()


def test_inside_the_band_only_the_routing_can_differ() -> None:
    agent = _sac(PENDULUM, 4, 2, seed=9)
    policy = export_agent(agent, PENDULUM)
    splits = [s for s in policy.nodes if isinstance(s, Split)]
    rng = np.random.default_rng(0)
    rows = []
    for _ in range(2000):
        s = splits[rng.integers(len(splits))]
        row = rng.normal(scale=[0.5, 0.1, 2.0, 2.0])
        row[s.feature] = s.threshold + rng.uniform(-1, 1) * BAND
        rows.append(row)
    x = np.array(rows)
    assert near_threshold(policy, x).all()
    double = Float64Tree(agent)
    tree_leaf = double.tree.leaf_index(torch.as_tensor(x)).numpy()
    same_leaf = tree_leaf == leaf_index(policy, x)
    assert same_leaf.mean() > 0.5
    got, want = double.leaf_values(x), evaluate(policy, x, raw=True)
    assert _same_bits(got[same_leaf], want[same_leaf]).all()


def test_discrete_copy_gives_the_ir_action() -> None:
    agent = make_ppo(make_env("CartPole-v1"), leaves=8, seed=0)
    randomize_signs(tree_of(agent), seed=3)
    policy = export_agent(agent, "CartPole-v1")
    x = probe_inputs(policy, 10_000, seed=4)
    far = ~near_threshold(policy, x)
    assert np.array_equal(Float64Tree(agent)(x)[far], evaluate(policy, x)[far])


def test_float64_episodes_are_the_ir_episodes() -> None:
    agent = _sac(PENDULUM, 4, 2, seed=1)
    policy = export_agent(agent, PENDULUM)
    returns, near = float64_returns(agent, policy, PENDULUM, 3, seed=10_000)
    assert near == 0 and returns == rollout(policy, PENDULUM, 3, seed=10_000)
    assert all(math.isfinite(r) for r in returns)
