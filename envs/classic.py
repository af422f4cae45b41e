"""Gymnasium's InvertedPendulum-v5 and LunarLanderContinuous-v3, carrying their schemas.

Subclasses rather than wrappers, so ``env.unwrapped.schema`` finds the schema.
Importing this module imports MuJoCo and Box2D; ``import envs`` does not.
"""

from __future__ import annotations

from typing import Any

from gymnasium.envs.box2d.lunar_lander import LunarLander
from gymnasium.envs.mujoco.inverted_pendulum_v5 import InvertedPendulumEnv

from .schemas import SCHEMAS


class InvertedPendulum(InvertedPendulumEnv):
    """InvertedPendulum-v5 with its ``schema``."""

    schema = SCHEMAS["InvertedPendulum-v5"]


class LunarLanderContinuous(LunarLander):
    """LunarLanderContinuous-v3 (``continuous=True``) with its ``schema``."""

    schema = SCHEMAS["LunarLanderContinuous-v3"]

    def __init__(self, **kwargs: Any) -> None:
        kwargs.setdefault("continuous", True)
        super().__init__(**kwargs)
