"""Environment schemas: what an environment's observation and action vectors are, as IR
inputs and outputs (``Schema``), and the schemas of Gymnasium's own environments.

gymnasium[mujoco]'s InvertedPendulum-v5 (continuous force), Box2D's LunarLanderContinuous-v3
(two engine throttles) and classic-control CartPole-v1 (discrete push). A range covers
every observation the policy is asked to act on: positions and angles the environment
terminates beyond are bounded by that limit (the terminal observation itself gets no
action). Where nothing in the simulator bounds a value, the range is an operating envelope
(stated in its description, wide against what episodes reach) or unbounded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from icct.ir import Input, Output


@dataclass(frozen=True)
class Schema:
    """Names, units and ranges of an environment's observation and action vectors.

    ``inputs`` has one entry per observation entry, in order. A Box action space has
    ``outputs`` (one per action entry); a Discrete one has ``actions`` (one name per index).
    """

    inputs: tuple[Input, ...]
    outputs: tuple[Output, ...] = ()
    actions: tuple[str, ...] | None = None


SCHEMAS: dict[str, Schema] = {
    "InvertedPendulum-v5": Schema(
        inputs=(
            Input("cart_position", "m", -1.0, 1.0, description="slider position"),
            Input(
                "pole_angle",
                "rad",
                -0.2,
                0.2,
                description="hinge angle from upright (the episode ends beyond 0.2)",
            ),
            Input(
                "cart_velocity",
                "m/s",
                -10.0,
                10.0,
                description="operating envelope (random episodes stay within ±2)",
            ),
            Input(
                "pole_angular_velocity",
                "rad/s",
                -10.0,
                10.0,
                description="operating envelope (random episodes stay within ±5)",
            ),
        ),
        outputs=(Output("force", "N", description="force on the cart"),),
    ),
    "LunarLanderContinuous-v3": Schema(
        inputs=(
            Input(
                "x",
                "",
                -1.0,
                1.0,
                description="horizontal position over the pad, in half "
                "screen widths (the episode ends at |x| >= 1)",
            ),
            Input(
                "y",
                "",
                -2.5,
                2.5,
                description="height over the pad, in half screen "
                "heights (envelope: gymnasium's observation bounds)",
            ),
            Input("vx", "", -10.0, 10.0, description="horizontal speed (envelope)"),
            Input("vy", "", -10.0, 10.0, description="vertical speed (envelope)"),
            Input(
                "angle",
                "rad",
                -2 * math.pi,
                2 * math.pi,
                description="lander angle, not wrapped (envelope)",
            ),
            Input("angular_velocity", "", -10.0, 10.0, description="20·ω/FPS (envelope)"),
            Input("left_leg_contact", "", 0.0, 1.0, description="1 when touching the ground"),
            Input("right_leg_contact", "", 0.0, 1.0, description="1 when touching the ground"),
        ),
        outputs=(
            Output("main_engine", "", description="<= 0: off; 0..1: throttle 50%..100%"),
            Output(
                "lateral_engine",
                "",
                description="< -0.5: left booster, > 0.5: right booster, else off",
            ),
        ),
    ),
    "CartPole-v1": Schema(
        inputs=(
            Input("cart_position", "m", -4.8, 4.8),
            Input("cart_velocity", "m/s"),
            Input("pole_angle", "rad", -0.41887902047863906, 0.41887902047863906),
            Input("pole_angular_velocity", "rad/s"),
        ),
        actions=("push_left", "push_right"),
    ),
}


def schema(env_id: str) -> Schema | None:
    """The schema of ``env_id``, or None when it has none (generic names are used then)."""
    return SCHEMAS.get(env_id)
