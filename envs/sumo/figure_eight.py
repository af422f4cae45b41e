"""Flow's figure eight (AccelEnv): 13 IDM cars + 1 AV on two 3/4 rings of radius 30 m that
cross at a right-of-way junction.

Observation: the 14 speeds / the speed limit's scale, then the 14 positions / the loop
length (read from the built lanes, junction lanes included: about 422 m in SUMO 1.28, not
Flow's hard-coded constant). Action: AV acceleration in [−3, 3]. Reward desired_velocity.
No warmup, horizon 1500. Every car runs speed mode 25, so SUMO's right of way at the
crossing keeps them from colliding.

- ``FigureEightEnv`` (icct/FigureEight-v0, Flow): limit 30 m/s, speeds/30, v* = 20.
- ``FigureEightAccelEnv`` (icct/FigureEightAccel-v0, ICCT): limit 12 m/s, speeds/12, v* = 5.
"""

from __future__ import annotations

import gymnasium
import numpy as np

from envs.schemas import Schema

from . import networks
from .loop_env import Layout
from .ring import AllCarsEnv, accel_output, speed_position_inputs


class FigureEightEnv(AllCarsEnv):
    """Flow's figure-eight preset."""

    layout = Layout(
        humans=13, human_driver="python", lanes=1, speed_limit=30.0, warmup=0, horizon=1500
    )
    speed_scale = 30.0
    target_velocity = 20.0

    @property
    def schema(self) -> Schema:
        return Schema(
            inputs=speed_position_inputs(self.ids, self.speed_scale, "the loop length"),
            outputs=(accel_output(3.0),),
        )

    def _action_space(self) -> gymnasium.spaces.Box:
        return gymnasium.spaces.Box(-3.0, 3.0, (1,), dtype=np.float64)

    def _network(self) -> networks.Network:
        return networks.figure_eight(radius=30.0, speed=self.layout.speed_limit)


class FigureEightAccelEnv(FigureEightEnv):
    """The ICCT preset: speed limit 12 m/s, speeds/12, v* = 5."""

    layout = Layout(
        humans=13, human_driver="python", lanes=1, speed_limit=12.0, warmup=0, horizon=1500
    )
    speed_scale = 12.0
    target_velocity = 5.0
