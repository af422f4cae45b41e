"""Lane keeping (highway-env ``lane-keeping-v0``) with one documented feature order.

The ego car drives at a constant 8.3 m/s, 10 Hz, on a straight lane and then a sine lane
(amplitude 5 m, period 100 m, width 10 m); the action steers the front wheels, mapped
from [-1, 1] onto ±π/3. Reward ``1 - (lat/10)²`` for the lateral offset from the centre
of the current lane; the episode never terminates, it is truncated by the time limit.

What this wrapper changes against highway-env 1.12.1, and why:

- The observation is one flat float64 vector of 12 features in the order of ``FEATURES``
  (highway-env returns a dict, and ``gymnasium``'s flatten sorts its keys into another
  order): the noisy vehicle state, its noisy time derivative, then the lane reference.
- The observation returned by ``step`` is computed after the step's simulation (highway-env
  computes it before, so it is one step stale), and the lane the reward and the reference
  are measured against is updated after the move too.
- The trajectory buffer (kept for rendering) is cleared on reset instead of growing.
- ``render_mode`` is accepted by the constructor (``gym.make(..., render_mode=...)``).

The episode length is a ``gym.make`` parameter: ``icct/LaneKeeping-v0`` has the 200 steps
every highway-env release registers; ``icct/LaneKeeping500-v0`` has the about 500 steps the
dissertation's returns (~476) imply.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces
from highway_env.envs.lane_keeping_env import LaneKeepingEnv

from icct.ir import Input, Output

from .schemas import Schema

# Heading of the first (straight) lane, from (50, 50) to (115, 15), and the steepest
# heading of the sine lane (slope amplitude 5·2π/100): the lane reference heading lies
# between them (both lanes are fixed by highway-env's _make_road). Widened by one double
# each way, since numpy's libm may round these differently from ours.
_HEADING_LOW = math.nextafter(math.atan2(15.0 - 50.0, 115.0 - 50.0), -math.inf)
_HEADING_HIGH = math.nextafter(math.atan(5.0 * (2.0 * math.pi / 100.0)), math.inf)

FEATURES: tuple[Input, ...] = (
    Input("lateral_position", "m", description="ego y (world frame) + U(±0.05) noise"),
    Input("heading", "rad", description="ego heading, not wrapped, + U(±0.05) noise"),
    Input("lateral_speed", "m/s", description="body-frame lateral speed + U(±0.05) noise"),
    Input("yaw_rate", "rad/s", description="+ U(±0.05) noise"),
    Input("lateral_position_rate", "m/s", description="dy/dt (world frame) + U(±0.05) noise"),
    Input("heading_rate", "rad/s", description="dψ/dt (= yaw rate) + U(±0.05) noise"),
    Input("lateral_acceleration", "m/s^2", description="d(lateral speed)/dt + U(±0.05) noise"),
    Input("yaw_acceleration", "rad/s^2", description="d(yaw rate)/dt + U(±0.05) noise"),
    Input("lane_center_y", "m", description="y of the lane centre beside the ego (no noise)"),
    Input(
        "lane_heading",
        "rad",
        _HEADING_LOW,
        _HEADING_HIGH,
        description="heading of the lane at the ego's position (no noise)",
    ),
    Input("reference_zero_0", "", 0.0, 0.0, description="always 0 (highway-env pads to 4)"),
    Input("reference_zero_1", "", 0.0, 0.0, description="always 0 (highway-env pads to 4)"),
)
ACTIONS: tuple[Output, ...] = (
    Output("steering", "", description="front-wheel angle as a fraction of π/3, in [-1, 1]"),
)
SCHEMA = Schema(FEATURES, ACTIONS)


class LaneKeeping(LaneKeepingEnv):
    """highway-env's lane keeping with a flat, documented, fresh observation."""

    lane: Any  # the lane being followed, set by highway-env's LaneKeepingEnv

    def __init__(self, config: dict | None = None, render_mode: str | None = None) -> None:
        super().__init__(config)
        self.render_mode = render_mode
        self.schema = SCHEMA

    def define_spaces(self) -> None:
        """highway-env's action space; an unbounded Box for the flat 12-vector (the
        ranges are in the schema; a Box with equal bounds would upset Gymnasium's checker)."""
        super().define_spaces()
        self.observation_space = spaces.Box(-np.inf, np.inf, (len(FEATURES),), np.float64)

    def _observe(self) -> np.ndarray:
        obs = self.observation_type.observe()
        return np.concatenate(
            [obs["state"][:, 0], obs["derivative"][:, 0], obs["reference_state"][:, 0]]
        ).astype(np.float64)

    def _reset(self) -> None:
        self.trajectory: list[Any] = []  # highway-env's buffers, kept for rendering
        self.interval_trajectory: list[Any] = []
        super()._reset()

    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed, options=options)
        return self._observe(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.store_data()
        self.action_type.act(action)
        self._simulate()
        if self.lanes and not self.lane.on_lane(self.vehicle.position):
            self.lane = self.lanes.pop(0)
        if self.render_mode == "human":
            self.render()
        return self._observe(), float(self._reward(action)), False, False, {}
