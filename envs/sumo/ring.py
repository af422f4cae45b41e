"""The ring scenarios: Flow's WaveAttenuationPO ring and the ICCT AccelEnv and lane-change rings.

- ``WaveAttenuationRingEnv`` (icct/Ring-v0): one lane, 21 IDM cars + 1 AV, the length drawn
  per reset as Flow does (``random.randint(220, 270)``: whole metres, so one network holds the
  51 rings and a reset just puts the cars on another; exact, no rounding). Observation
  [v_av/15, (v_lead − v_av)/15, ((x_lead − x_av) mod L)/270], x being the front bumper's
  position along the ring, so the last entry is Flow's front-to-front distance (it includes
  the leader's 5 m length). Action: acceleration in [−1, 1]. Reward 0.2·mean(v) − 4·|a|.
  Warmup 750, horizon 3000; 50 m of the ring are left empty at reset (Flow's bunching=50).
- ``AccelRingEnv`` (icct/RingAccel-v0): 230 m, 21 IDM + 1 AV, observation the 22 speeds/30
  then the 22 positions/230 (cars sorted by id: human_00..human_20, rl_0), acceleration
  [−1, 1], desired_velocity reward with v* = 20. Warmup 100, horizon 750.
- ``MultiLaneRingEnv`` (icct/MultiLaneRing-v0): two lanes, 230 m, limit 12 m/s, 21 cars on
  SUMO's IDM (Flow's SUMO defaults) + 1 AV; observation speeds/12, positions/230, lane/2;
  action [acceleration ±3, lane change ±1 → −1 below −0.5, +1 above 0.5, else 0];
  desired_velocity with v* = 5. Warmup 750, horizon 1500. Nothing here is random (SUMO's
  IDM has no noise, the start is even), so every seed gives the same trajectory. The AV's
  lane changes only avoid immediate collisions (lane-change mode 256), so a cut-in can
  make a follower crash, which ends the episode.
"""

from __future__ import annotations

import gymnasium
import numpy as np

from envs.schemas import Schema
from icct.ir import Input, Output

from . import networks
from .loop_env import AV_ID, Layout, LoopTrafficEnv
from .rewards import desired_velocity, wave_attenuation
from .simulation import Traffic

RING_LENGTHS = tuple(range(220, 271))
MAX_RING_LENGTH = 270.0
PO_SPEED_SCALE = 15.0


def accel_output(limit: float) -> Output:
    """The AV's acceleration command, clipped to ±limit (shared by the ring and figure eight)."""
    return Output(
        "acceleration",
        "m/s^2",
        description=f"AV acceleration command, clipped to [-{limit:g}, {limit:g}]",
    )


def speed_position_inputs(
    ids: tuple[str, ...], speed_scale: float, length: str
) -> tuple[Input, ...]:
    """Every car's speed/``speed_scale``, then every car's position/``length``."""
    speeds = tuple(
        Input(f"speed_{car}", "1", 0.0, 1.0, description=f"speed of {car} / {speed_scale:g} m/s")
        for car in ids
    )
    positions = tuple(
        Input(
            f"position_{car}",
            "1",
            0.0,
            1.0,
            description=f"distance of {car} along the loop / {length}",
        )
        for car in ids
    )
    return speeds + positions


class AllCarsEnv(LoopTrafficEnv):
    """Flow's AccelEnv MDP: every car's speed/``speed_scale`` then position/loop length,
    and the desired_velocity reward with v* = ``target_velocity``."""

    speed_scale: float
    target_velocity: float

    def _observe(self, traffic: Traffic) -> np.ndarray:
        return np.concatenate(
            [traffic.speed / self.speed_scale, traffic.position / self.loop_length]
        )

    def _reward(self, traffic: Traffic, action: np.ndarray, crashed: bool) -> float:
        return desired_velocity(traffic.speed, self.target_velocity, crashed)


class WaveAttenuationRingEnv(LoopTrafficEnv):
    """Flow's WaveAttenuationPOEnv: the AV sees only itself and its leader."""

    layout = Layout(
        humans=21,
        human_driver="python",
        lanes=1,
        speed_limit=30.0,
        warmup=750,
        horizon=3000,
        bunching=50.0,
    )

    def __init__(self, ring_lengths: tuple[int, ...] = RING_LENGTHS, **kwargs) -> None:
        """``ring_lengths``: the whole-metre lengths a reset draws from (Flow: 220..270)."""
        self.ring_lengths = tuple(sorted(ring_lengths))
        super().__init__(**kwargs)

    @property
    def schema(self) -> Schema:
        return Schema(
            inputs=(
                Input("av_speed", "1", 0.0, 30.0 / PO_SPEED_SCALE, description="AV speed / 15 m/s"),
                Input(
                    "leader_relative_speed",
                    "1",
                    -30.0 / PO_SPEED_SCALE,
                    30.0 / PO_SPEED_SCALE,
                    description="(leader speed - AV speed) / 15 m/s",
                ),
                Input(
                    "leader_distance",
                    "1",
                    0.0,
                    1.0,
                    description="(leader position - AV position) mod ring length / 270 m",
                ),
            ),
            outputs=(accel_output(1.0),),
        )

    def _action_space(self) -> gymnasium.spaces.Box:
        return gymnasium.spaces.Box(-1.0, 1.0, (1,), dtype=np.float64)

    def _network(self) -> networks.Network:
        return networks.rings(self.ring_lengths, lanes=1, speed=self.layout.speed_limit)

    def _choose_loop(self) -> str:
        return f"ring{self.ring_lengths[self.np_random.integers(len(self.ring_lengths))]}"

    def _observe(self, traffic: Traffic) -> np.ndarray:
        av = self.av
        lead = traffic.leader[av] if traffic.leader[av] is not None else av
        return np.array(
            [
                traffic.speed[av] / PO_SPEED_SCALE,
                (traffic.speed[lead] - traffic.speed[av]) / PO_SPEED_SCALE,
                (traffic.position[lead] - traffic.position[av])
                % self.loop_length
                / MAX_RING_LENGTH,
            ]
        )

    def _reward(self, traffic: Traffic, action: np.ndarray, crashed: bool) -> float:
        return wave_attenuation(traffic.speed, action, crashed)


class AccelRingEnv(AllCarsEnv):
    """The ICCT preset of Flow's AccelEnv on a 230 m ring: the AV sees every car."""

    layout = Layout(
        humans=21, human_driver="python", lanes=1, speed_limit=30.0, warmup=100, horizon=750
    )
    length = 230
    speed_scale = 30.0
    target_velocity = 20.0

    @property
    def schema(self) -> Schema:
        return Schema(
            inputs=speed_position_inputs(self.ids, self.speed_scale, "230 m"),
            outputs=(accel_output(1.0),),
        )

    def _action_space(self) -> gymnasium.spaces.Box:
        return gymnasium.spaces.Box(-1.0, 1.0, (1,), dtype=np.float64)

    def _network(self) -> networks.Network:
        return networks.rings((self.length,), lanes=1, speed=self.layout.speed_limit)


class MultiLaneRingEnv(LoopTrafficEnv):
    """The ICCT preset of Flow's LaneChangeAccelEnv on a two-lane 230 m ring."""

    layout = Layout(
        humans=21, human_driver="sumo", lanes=2, speed_limit=12.0, warmup=750, horizon=1500
    )
    length = 230
    target_velocity = 5.0

    @property
    def schema(self) -> Schema:
        lanes = tuple(
            Input(f"lane_{car}", "1", 0.0, 0.5, description=f"lane index of {car} / 2")
            for car in self.ids
        )
        return Schema(
            inputs=speed_position_inputs(self.ids, self.layout.speed_limit, "230 m") + lanes,
            outputs=(
                accel_output(3.0),
                Output(
                    "lane_change",
                    "1",
                    description=(
                        "below -0.5: one lane right, above 0.5: one lane left, else stay; "
                        "clipped to [-1, 1]"
                    ),
                ),
            ),
        )

    def _action_space(self) -> gymnasium.spaces.Box:
        return gymnasium.spaces.Box(np.array([-3.0, -1.0]), np.array([3.0, 1.0]), dtype=np.float64)

    def _network(self) -> networks.Network:
        return networks.rings((self.length,), lanes=2, speed=self.layout.speed_limit)

    def _apply_action(self, traffic: Traffic, action: np.ndarray) -> None:
        super()._apply_action(traffic, action)
        direction = 1 if action[1] > 0.5 else -1 if action[1] < -0.5 else 0
        lane = int(traffic.lane[self.av])
        target = min(max(lane + direction, 0), self.layout.lanes - 1)
        if target != lane:
            assert self.session is not None
            self.session.change_lane(AV_ID, target)

    def _observe(self, traffic: Traffic) -> np.ndarray:
        return np.concatenate(
            [
                traffic.speed / self.layout.speed_limit,
                traffic.position / self.loop_length,
                traffic.lane / self.layout.lanes,
            ]
        )

    def _reward(self, traffic: Traffic, action: np.ndarray, crashed: bool) -> float:
        return desired_velocity(traffic.speed, self.target_velocity, crashed)
