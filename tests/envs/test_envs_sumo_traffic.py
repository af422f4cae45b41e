"""Traffic physics of the SUMO scenarios: stop-and-go waves on the human ring and their
damping by an AV, no collisions on the figure eight, libsumo == traci."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

pytest.importorskip("libsumo")

from envs.sumo import register_sumo_envs
from envs.sumo.ring import AccelRingEnv, WaveAttenuationRingEnv

register_sumo_envs()


def ring_speeds(all_human: bool, steps: int = 1500) -> np.ndarray:
    env = WaveAttenuationRingEnv(ring_lengths=(260,), all_human=all_human)
    try:
        env.reset(seed=0)  # 750 warmup steps
        speeds = []
        for _ in range(steps):
            _, _, terminated, _, _ = env.step(np.zeros(1))
            assert not terminated
            speeds.append(env.traffic.speed.copy())
        return np.array(speeds)[-1000:]
    finally:
        env.close()


def test_human_ring_waves_and_an_av_holding_its_speed_damps_them() -> None:
    humans = ring_speeds(all_human=True)
    assert humans.min() < 1.0  # cars nearly stop ...
    assert humans.max() > 5.0  # ... and speed up again
    assert humans.std(axis=1).mean() > 1.0
    damped = ring_speeds(all_human=False)
    assert damped.min() > 2.0
    assert damped.std(axis=1).mean() < 0.2 * humans.std(axis=1).mean()


@pytest.mark.parametrize("env_id", ["icct/FigureEight-v0", "icct/FigureEightAccel-v0"])
def test_figure_eight_has_no_collisions_under_its_speed_mode(env_id: str) -> None:
    env = gymnasium.make(env_id)
    try:
        env.reset(seed=0)
        import libsumo

        for step in range(1500):
            action = np.array([3.0 if (step // 100) % 2 == 0 else -3.0])
            _, _, terminated, truncated, info = env.step(action)
            assert not info["crashed"] and not terminated
            assert libsumo.simulation.getCollidingVehiclesNumber() == 0
        assert truncated
    finally:
        env.close()


def test_traci_gives_the_libsumo_trajectory() -> None:
    pytest.importorskip("traci")

    def run(backend: str) -> np.ndarray:
        env = AccelRingEnv(backend=backend)
        try:
            observations = [env.reset(seed=9)[0]]
            observations += [env.step(np.array([0.5 * np.sin(k / 5)]))[0] for k in range(40)]
            return np.array(observations)
        finally:
            env.close()

    np.testing.assert_array_equal(run("traci"), run("libsumo"))
