"""Experts for the distillation tests, named as ``tests.support.distill_experts:NAME``."""

from __future__ import annotations

import math

import numpy as np

# A squashed linear controller of the pendulum on two features, which a 1-leaf ICCT with
# 2-feature leaves represents exactly: force = 3·tanh(2·pole_angle + 0.5·ω + 0.1).
GAINS = {"pole_angle": 2.0, "pole_angular_velocity": 0.5}
BIAS = 0.1


def linear(obs: np.ndarray) -> np.ndarray:
    return np.array(
        [
            3.0
            * math.tanh(
                GAINS["pole_angle"] * obs[1] + GAINS["pole_angular_velocity"] * obs[3] + BIAS
            )
        ]
    )


def pole_velocity_sign(obs: np.ndarray) -> int:
    """CartPole: push right iff the pole turns right (a 2-leaf tree represents it)."""
    return int(obs[3] > 0.0)


def wrong_shape(obs: np.ndarray) -> np.ndarray:
    return np.zeros(3)


def fails(obs: np.ndarray) -> np.ndarray:
    raise RuntimeError("this expert always fails")


not_callable = 3
