"""Feature and action schemas of built-in Gymnasium environments, as IR inputs and outputs.

Only the environments the learners use by default: gymnasium[mujoco]'s InvertedPendulum-v5
(continuous force) and classic-control CartPole-v1 (discrete push). Ranges are the
physical operating domain each environment keeps (it terminates outside it); velocities
are bounded by what an episode reaches, or unbounded where nothing limits them.
"""

from __future__ import annotations

from icct.ir import Input, Output

from .schema import Schema

SCHEMAS: dict[str, Schema] = {
    "InvertedPendulum-v5": Schema(
        inputs=(
            Input("cart_position", "m", -1.0, 1.0, description="slider position"),
            Input("pole_angle", "rad", -0.2, 0.2,
                  description="hinge angle from upright (the episode ends beyond 0.2)"),
            Input("cart_velocity", "m/s", -10.0, 10.0),
            Input("pole_angular_velocity", "rad/s", -10.0, 10.0),
        ),
        outputs=(Output("force", "N", description="force on the cart"),),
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
