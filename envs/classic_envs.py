"""Gymnasium's InvertedPendulum-v5 and LunarLanderContinuous-v3, carrying their schemas.

Subclasses rather than wrappers, so ``env.unwrapped.feature_schema`` finds the schema.
Importing this module imports MuJoCo and Box2D; ``import envs`` does not.
"""

from __future__ import annotations

from gymnasium.envs.box2d.lunar_lander import LunarLander
from gymnasium.envs.mujoco.inverted_pendulum_v5 import InvertedPendulumEnv

from .classic import SCHEMAS


class InvertedPendulum(InvertedPendulumEnv):
    """InvertedPendulum-v5 with ``feature_schema`` and ``action_schema``."""

    schema = SCHEMAS["InvertedPendulum-v5"]
    feature_schema = schema.inputs
    action_schema = schema.outputs


class LunarLanderContinuous(LunarLander):
    """LunarLanderContinuous-v3 (``continuous=True``) with its schemas."""

    schema = SCHEMAS["LunarLanderContinuous-v3"]
    feature_schema = schema.inputs
    action_schema = schema.outputs

    def __init__(self, **kwargs: object) -> None:
        kwargs.setdefault("continuous", True)
        super().__init__(**kwargs)  # type: ignore[arg-type]
