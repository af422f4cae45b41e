"""The SUMO scenarios: schemas, ranges, determinism, MDP formulas against hand computations,
insertion, the one-simulation guard and the vectorized helper.

Every env here is closed before the next starts: libsumo runs one simulation per process.
"""

from __future__ import annotations

import hashlib
import math

import gymnasium
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("libsumo")

import envs
from envs.sumo import make_vec_env, register_sumo_envs
from envs.sumo.loop_env import AV_ID, Layout
from envs.sumo.ring import AccelRingEnv, WaveAttenuationRingEnv
from envs.sumo.simulation import active_session

register_sumo_envs()
IDS = (
    "icct/Ring-v0",
    "icct/RingAccel-v0",
    "icct/MultiLaneRing-v0",
    "icct/FigureEight-v0",
    "icct/FigureEightAccel-v0",
)
HORIZONS = {
    "icct/Ring-v0": 3000,
    "icct/RingAccel-v0": 750,
    "icct/MultiLaneRing-v0": 1500,
    "icct/FigureEight-v0": 1500,
    "icct/FigureEightAccel-v0": 1500,
}


def libsumo():
    import libsumo as module

    return module


def obs_hash(observations: list[np.ndarray]) -> str:
    return hashlib.sha256(b"".join(o.tobytes() for o in observations)).hexdigest()


@pytest.mark.parametrize("env_id", IDS)
def test_schema_matches_spaces_and_registration(env_id: str) -> None:
    env = gymnasium.make(env_id)
    try:
        unwrapped = env.unwrapped
        assert env.spec.max_episode_steps == HORIZONS[env_id] == unwrapped.layout.horizon
        assert envs.schema_of(env) == unwrapped.schema
        assert len(unwrapped.schema.outputs) == env.action_space.shape[0]
        assert active_session() is None  # construction alone never starts SUMO
        obs, _ = env.reset(seed=0)
        assert obs.shape == (len(unwrapped.schema.inputs),)
        assert len({i.name for i in unwrapped.schema.inputs}) == obs.size
    finally:
        env.close()
    assert active_session() is None


@pytest.mark.parametrize("env_id", IDS)
@settings(max_examples=3)
@given(
    seed=st.integers(0, 2**31 - 1),
    actions=st.lists(st.floats(-4.0, 4.0, allow_nan=False), min_size=2, max_size=2),
)
def test_observations_stay_in_declared_ranges(env_id: str, seed: int, actions: list[float]) -> None:
    env = gymnasium.make(env_id)
    try:
        schema = env.unwrapped.schema.inputs
        low = np.array([i.low for i in schema])
        high = np.array([i.high for i in schema])
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        action = np.array(actions[: env.action_space.shape[0]])
        for step in range(150):
            assert np.all(obs >= low) and np.all(obs <= high), (step, obs)
            if step % 10 == 0:  # a held action, then a fresh random one (out of range too)
                action = rng.uniform(-4.0, 4.0, env.action_space.shape)
            obs, _, terminated, _, _ = env.step(action)
            if terminated:  # a crash (a cut-in on the two-lane ring can cause one)
                assert np.all(obs >= low) and np.all(obs <= high), (step, obs)
                obs, _ = env.reset()
    finally:
        env.close()


@pytest.mark.parametrize(
    "env_id,seeded",
    [
        ("icct/Ring-v0", True),
        ("icct/FigureEight-v0", True),
        # every car there is on SUMO's noise-free IDM and starts evenly spaced: nothing is drawn
        ("icct/MultiLaneRing-v0", False),
    ],
)
def test_same_seed_same_trajectory_different_seed_differs(env_id: str, seeded: bool) -> None:
    env = gymnasium.make(env_id)
    try:

        def run(seed: int) -> str:
            obs, _ = env.reset(seed=seed)
            observations = [obs]
            rng = np.random.default_rng(7)
            for _ in range(60):
                observations.append(
                    env.step(
                        env.action_space.low
                        + rng.random(env.action_space.shape)
                        * (env.action_space.high - env.action_space.low)
                    )[0]
                )
            return obs_hash(observations)

        first = run(1)
        other = run(2)
        assert run(1) == first  # after another episode in the same simulation
        assert (other != first) == seeded
    finally:
        env.close()


def read_positions(edges_of_loop: tuple[str, ...], ids: tuple[str, ...]) -> np.ndarray:
    """Position of each car along the loop by SUMO's own road distance from the loop start."""
    sumo = libsumo()
    return np.array(
        [
            sumo.simulation.getDistanceRoad(
                edges_of_loop[0],
                0.0,
                sumo.vehicle.getRoadID(car),
                sumo.vehicle.getLanePosition(car),
                isDriving=True,
            )
            for car in ids
        ]
    )


def loop_length(edges_of_loop: tuple[str, ...]) -> float:
    """Start of the loop to the end of its last edge, plus the junction back to the start."""
    sumo = libsumo()
    first, last = edges_of_loop[0], edges_of_loop[-1]
    end = sumo.lane.getLength(f"{last}_0")
    return sumo.simulation.getDistanceRoad(
        first, 0.0, last, end, isDriving=True
    ) + sumo.simulation.getDistanceRoad(last, end, first, 0.0, isDriving=True)


def test_wave_attenuation_observation_and_reward_by_hand() -> None:
    env = WaveAttenuationRingEnv()
    try:
        _, info = env.reset(seed=3)
        sumo = libsumo()
        length = int(info["loop"].removeprefix("ring"))
        assert 220 <= length <= 270
        edges = tuple(f"ring{length}_{e}" for e in ("bottom", "right", "top", "left"))
        assert loop_length(edges) == pytest.approx(length)
        for action in (0.4, -2.0, 0.0):
            obs, reward, *_ = env.step(np.array([action]))
            v_av = sumo.vehicle.getSpeed(AV_ID)
            lead, _ = sumo.vehicle.getLeader(AV_ID, 1000.0)
            v_lead = sumo.vehicle.getSpeed(lead)
            x_av, x_lead = read_positions(edges, (AV_ID, lead))
            expected = [v_av / 15, (v_lead - v_av) / 15, ((x_lead - x_av) % length) / 270]
            np.testing.assert_allclose(obs, expected, rtol=0, atol=1e-9)
            speeds = [sumo.vehicle.getSpeed(car) for car in sumo.vehicle.getIDList()]
            clipped = min(max(action, -1.0), 1.0)
            assert reward == pytest.approx(4 * sum(speeds) / len(speeds) / 20 - 4 * abs(clipped))
    finally:
        env.close()


@pytest.mark.parametrize(
    "env_id,target,scale",
    [
        ("icct/RingAccel-v0", 20.0, 30.0),
        ("icct/FigureEight-v0", 20.0, 30.0),
        ("icct/FigureEightAccel-v0", 5.0, 12.0),
        ("icct/MultiLaneRing-v0", 5.0, 12.0),
    ],
)
def test_speed_position_observation_and_desired_velocity_by_hand(
    env_id: str, target: float, scale: float
) -> None:
    env = gymnasium.make(env_id)
    try:
        env.reset(seed=5)
        sumo = libsumo()
        ids = sorted(sumo.vehicle.getIDList())
        assert len(ids) == len(env.unwrapped.ids)
        edges = next(iter(env.unwrapped._loops.values()))
        length = loop_length(edges)
        for _ in range(40):
            obs, reward, *_ = env.step(np.full(env.action_space.shape, 0.3))
        speeds = np.array([sumo.vehicle.getSpeed(car) for car in ids])
        n = len(ids)
        np.testing.assert_allclose(obs[:n], speeds / scale, rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            obs[n : 2 * n], read_positions(edges, tuple(ids)) / length, rtol=0, atol=1e-9
        )
        if env_id == "icct/MultiLaneRing-v0":
            lanes = [sumo.vehicle.getLaneIndex(car) / 2 for car in ids]
            np.testing.assert_array_equal(obs[2 * n :], lanes)
        best = math.sqrt(sum(target**2 for _ in ids))
        cost = math.sqrt(sum((v - target) ** 2 for v in speeds))
        assert reward == pytest.approx(max(best - cost, 0.0) / best, abs=1e-12)
        assert all(
            sumo.vehicle.getSpeedMode(car) == 25
            for car in ids
            if env_id != "icct/MultiLaneRing-v0" or car == AV_ID
        )
    finally:
        env.close()


def test_multi_lane_action_moves_the_av_between_lanes() -> None:
    env = gymnasium.make("icct/MultiLaneRing-v0")
    try:
        env.reset(seed=0)
        lane_of_av = -1  # the AV's lane entry is the last observation entry
        # It starts in lane 1 beside human_20; braking lets it fall back into a gap.
        for wanted, push in ((0.0, -0.9), (0.5, 0.9)):
            lanes = [env.step(np.array([-0.5, push]))[0][lane_of_av] for _ in range(200)]
            assert wanted in lanes  # SUMO changes lane once the gap is safe
            assert lanes[-1] == wanted
        lanes = [env.step(np.array([-0.5, -0.5]))[0][lane_of_av] for _ in range(100)]
        assert set(lanes) == {0.5}  # -0.5 is not below the threshold
    finally:
        env.close()


def test_followers_invert_the_leader_map() -> None:
    env = AccelRingEnv()
    try:
        env.reset(seed=0)
        traffic = env.traffic
        assert all(traffic.followers[lead] == car for car, lead in enumerate(traffic.leader))
        sumo = libsumo()
        for car, lead in enumerate(traffic.leader):
            assert sumo.vehicle.getLeader(env.ids[car], 1000.0)[0] == env.ids[lead]
    finally:
        env.close()


class _CrowdedRing(AccelRingEnv):
    layout = Layout(
        humans=21,
        human_driver="python",
        lanes=1,
        speed_limit=30.0,
        warmup=0,
        horizon=10,
        bunching=200.0,
    )


def test_every_car_is_inserted_or_reset_raises() -> None:
    env = AccelRingEnv()
    try:
        env.reset(seed=0)
        assert libsumo().simulation.getPendingVehicles() == ()
        assert len(libsumo().vehicle.getIDList()) == 22
    finally:
        env.close()
    crowded = _CrowdedRing()  # 22 cars of 5 m in 30 m: SUMO cannot insert them
    try:
        with pytest.raises(RuntimeError, match="pending"):
            crowded.reset(seed=0)
    finally:
        crowded.close()


def test_a_second_simulation_in_one_process_raises_until_the_first_closes() -> None:
    first, second = AccelRingEnv(), AccelRingEnv()
    try:
        first.reset(seed=0)
        with pytest.raises(RuntimeError, match="make_vec_env"):
            second.reset(seed=0)
        first.close()
        second.reset(seed=0)
        assert active_session() is second.session
    finally:
        first.close()
        second.close()
    assert active_session() is None


def test_missing_backend_names_the_package() -> None:
    with pytest.raises(ImportError, match="pip install"):
        AccelRingEnv(backend="no_such_sumo_backend")


def test_vectorized_helper_never_starts_sumo_in_the_parent() -> None:
    vec = make_vec_env("icct/RingAccel-v0", 2, seed=4)
    try:
        assert active_session() is None
        obs, _ = vec.reset()
        assert obs.shape == (2, 44)
        for _ in range(3):
            obs, *_ = vec.step(np.zeros((2, 1)))
        assert active_session() is None
        assert not np.array_equal(obs[0], obs[1])  # seeds 4 and 5
    finally:
        vec.close()
