"""The non-SUMO environments: registration, schemas against real rollouts, determinism, and
the lane-keeping wrapper's fixes (fresh observation, documented order, cleared buffer)."""

from __future__ import annotations

import hashlib
import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import envs
from icct.ir import ConstantLeaf, Policy, dumps, loads

OWN_IDS = ("icct/LaneKeeping-v0", "icct/InvertedPendulum-v5", "icct/LunarLanderContinuous-v3")
SUMO_IDS = (
    "icct/Ring-v0",
    "icct/RingAccel-v0",
    "icct/MultiLaneRing-v0",
    "icct/FigureEight-v0",
    "icct/FigureEightAccel-v0",
)


def _rollout(env: gym.Env, seed: int, steps: int) -> list[np.ndarray]:
    """Observations the policy acts on (a terminal observation gets no action). Actions
    come from our own generator: highway-env remakes its action space on every reset."""
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    obs, _ = env.reset(seed=seed)
    seen = [obs]
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(rng.uniform(low, high))
        if terminated:
            obs, _ = env.reset(seed=seed + 1)
        seen.append(obs)
        if truncated:
            obs, _ = env.reset()
            seen.append(obs)
    return seen


def _digest(observations: list[np.ndarray]) -> str:
    return hashlib.sha256(
        b"".join(np.asarray(o, np.float64).tobytes() for o in observations)
    ).hexdigest()


def test_every_issue_id_is_registered_on_import() -> None:
    for env_id in (*OWN_IDS, "icct/LaneKeeping500-v0", *SUMO_IDS):
        assert env_id in gym.registry, env_id
        assert env_id in envs.ENV_IDS


@pytest.mark.parametrize("env_id", OWN_IDS)
def test_schema_matches_spaces_and_builds_an_ir_policy(env_id: str) -> None:
    env = gym.make(env_id)
    try:
        schema = envs.schema_of(env)
        assert schema is not None
        # found through any wrapper: gym.make's own and one more around them
        assert envs.schema_of(gym.wrappers.RecordEpisodeStatistics(env)) == schema
        assert len(schema.inputs) == env.observation_space.shape[0]
        assert len(schema.outputs) == env.action_space.shape[0]
        names = [i.name for i in schema.inputs] + [o.name for o in schema.outputs]
        assert len(set(names)) == len(names)
        policy = Policy(
            name="probe",
            inputs=schema.inputs,
            outputs=schema.outputs,
            nodes=(ConstantLeaf((0.0,) * len(schema.outputs)),),
        )
        assert loads(dumps(policy)) == policy
    finally:
        env.close()
    assert envs.schema_for(env_id) == schema


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1))
@pytest.mark.parametrize("env_id", OWN_IDS)
def test_observations_stay_inside_the_declared_ranges(env_id: str, seed: int) -> None:
    env = gym.make(env_id)
    try:
        inputs = envs.schema_of(env).inputs
        for obs in _rollout(env, seed, 300):
            for value, feature in zip(obs, inputs, strict=True):
                assert math.isfinite(value), feature.name
                if feature.low is not None:
                    assert value >= feature.low, (feature.name, value)
                if feature.high is not None:
                    assert value <= feature.high, (feature.name, value)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", OWN_IDS)
def test_same_seed_same_trajectory_other_seed_differs(env_id: str) -> None:
    digests = []
    for seed in (7, 7, 8):
        env = gym.make(env_id)
        digests.append(_digest(_rollout(env, seed, 120)))
        env.close()
    assert digests[0] == digests[1]
    assert digests[0] != digests[2]


def _lane_keeping() -> gym.Env:
    return gym.make("icct/LaneKeeping-v0")


def test_lane_keeping_observation_is_fresh_and_in_the_documented_order() -> None:
    env = _lane_keeping()
    base = env.unwrapped
    env.reset(seed=3)
    noise = 0.05
    for step in range(60):
        before = base.vehicle.state[:, 0].copy()
        obs, _, _, _, _ = env.step(np.array([0.8 if step < 30 else -0.8]))
        # state = [x, y, heading, speed, lateral speed, yaw rate]; the observation starts
        # with y, heading, lateral speed, yaw rate (+ U(±0.05)) of the state *after* the step.
        after = base.vehicle.state[:, 0]
        assert np.all(np.abs(obs[0:4] - after[[1, 2, 4, 5]]) <= noise)
        derivative = base.vehicle.derivative[:, 0]
        assert np.all(np.abs(obs[4:8] - derivative[[1, 2, 4, 5]]) <= noise)
        assert obs[10] == 0.0 and obs[11] == 0.0
        if step == 5:
            # a hard steer moves the heading by more than the noise band in one step
            assert abs(after[2] - before[2]) > 2 * noise
            assert abs(obs[1] - before[2]) > 0.0
    env.close()


def test_lane_keeping_reference_and_reward_on_the_sine_lane() -> None:
    """Against the road's own definition: centre y = 5·sin(2πx/100), heading
    atan(5·2π/100·cos(2πx/100)), reward 1 − (lateral offset / 10)²."""
    env = _lane_keeping()
    base = env.unwrapped
    env.reset(seed=0)
    checked = 0
    for _ in range(200):
        obs, reward, _, _, _ = env.step(np.array([0.0]))
        if base.lane is not base.road.network.get_lane(("a", "b", 0)):
            continue
        x, y = base.vehicle.position
        centre = 5.0 * math.sin(2 * math.pi * x / 100.0)
        assert obs[8] == pytest.approx(centre, abs=1e-9)
        assert obs[9] == pytest.approx(
            math.atan(0.1 * math.pi * math.cos(2 * math.pi * x / 100)), abs=1e-12
        )
        assert reward == pytest.approx(1.0 - ((y - centre) / 10.0) ** 2, abs=1e-9)
        checked += 1
    env.close()
    assert checked > 50


def test_lane_keeping_buffer_cleared_on_reset_and_episode_lengths() -> None:
    for env_id, length in (("icct/LaneKeeping-v0", 200), ("icct/LaneKeeping500-v0", 500)):
        env = gym.make(env_id)
        env.reset(seed=1)
        steps, truncated = 0, False
        while not truncated:
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            assert not terminated
            steps += 1
        assert steps == length
        assert len(env.unwrapped.trajectory) == length
        env.reset(seed=2)
        assert env.unwrapped.trajectory == []
        env.close()
    longer = gym.make("icct/LaneKeeping-v0", max_episode_steps=500)
    assert longer.spec.max_episode_steps == 500
    longer.close()


def test_lane_keeping_accepts_a_render_mode() -> None:
    env = gym.make("icct/LaneKeeping-v0", render_mode="rgb_array")
    assert env.unwrapped.render_mode == "rgb_array"
    env.close()


def test_lunar_lander_is_the_continuous_variant() -> None:
    env = gym.make("icct/LunarLanderContinuous-v3")
    assert env.unwrapped.continuous
    assert env.action_space.shape == (2,)
    env.close()


def test_schema_for_an_unknown_id_names_it() -> None:
    with pytest.raises(ValueError, match="NoSuch-v0"):
        envs.schema_for("NoSuch-v0")
