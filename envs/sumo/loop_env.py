"""The Gymnasium environment shared by the ring and figure-eight scenarios (Flow's mechanics).

Cars drive round a closed loop. Human cars follow the Python IDM (``idm.py``, noise from the
env's seeded generator) or SUMO's own IDM; each step their accelerations, then the AV's, are
applied as Flow does (slowDown to max(v + a·dt, 0) within 1 ms), then SUMO advances 0.1 s.

Episode layout (Flow's): ``reset`` removes every car, re-adds them evenly spaced at rest,
then runs the warmup steps with no RL action (the AV is driven by SUMO's car-following model
meanwhile, as in Flow); the episode is then ``horizon`` RL steps, truncated after the last.
A crash (collision or teleport) terminates it with reward 0.

SUMO starts on the first ``reset``, not in the constructor: gymnasium's AsyncVectorEnv builds
one throw-away env in the parent process to read the spaces, and that must not start SUMO.
"""

from __future__ import annotations

import abc
import importlib.util
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium
import numpy as np

from envs.schemas import Schema

from . import networks
from .idm import IDM
from .simulation import STEP_LENGTH, Session, Traffic, VehicleType

AV_ID = "rl_0"
SPEED_MODE_RIGHT_OF_WAY = 25  # Flow's "right_of_way": safe speed, right of way, red lights
LANE_CHANGE_NO_LC_SAFE = 512  # Flow's "no_lc_safe": humans never change lane on their own
# The AV's requested changes only avoid immediate collisions: under 512 SUMO also demands the
# new follower's brake gap, which the evenly spaced two-lane ring almost never offers.
LANE_CHANGE_AV = 256


@dataclass(frozen=True)
class Layout:
    """A scenario's road and cars."""

    humans: int
    human_driver: str  # "python" (idm.IDM with noise) or "sumo" (SUMO's IDM, no noise)
    lanes: int
    speed_limit: float
    warmup: int
    horizon: int
    bunching: float = 0.0  # metres of the loop left empty at reset (Flow's InitialConfig)


class LoopTrafficEnv(gymnasium.Env, abc.ABC):
    """Base class: a loop network, its cars, stepping and reset; subclasses define the MDP."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}  # type: ignore[misc]  # gymnasium: per instance
    layout: ClassVar[Layout]
    idm: ClassVar[IDM] = IDM()
    action_space: gymnasium.spaces.Box  # set from _action_space() in __init__

    def __init__(
        self,
        seed: int | None = None,
        all_human: bool = False,
        sumo_seed: int = 0,
        backend: str = "libsumo",
    ) -> None:
        """``seed`` seeds the generator at the first reset that is given none;
        ``all_human`` drives the AV by the Python IDM too (a baseline; actions ignored);
        ``sumo_seed`` is SUMO's --seed; ``backend`` "libsumo" or "traci" (slower, same run)."""
        if importlib.util.find_spec(backend) is None:
            raise ImportError(
                f"the SUMO environments need {backend}: pip install "
                f"eclipse-sumo==1.28.0 {backend}==1.28.0 sumolib==1.28.0"
            )
        self._first_seed = seed
        self.all_human = all_human
        self.sumo_seed = sumo_seed
        self.backend = backend
        self.ids = (*(f"human_{k:02d}" for k in range(self.layout.humans)), AV_ID)
        inputs = self.schema.inputs
        self.observation_space = gymnasium.spaces.Box(
            np.array([i.low for i in inputs]), np.array([i.high for i in inputs]), dtype=np.float64
        )
        self.action_space = self._action_space()
        self.av = len(self.ids) - 1
        self.session: Session | None = None
        self.loop_length = math.nan
        self.traffic: Traffic | None = None
        self._loops: dict[str, tuple[str, ...]] = {}
        self._lengths: dict[str, float] = {}
        self._steps = 0

    # --- what subclasses define -------------------------------------------------------
    @property
    @abc.abstractmethod
    def schema(self) -> Schema:
        """The observation and action vectors as IR inputs/outputs."""

    @abc.abstractmethod
    def _action_space(self) -> gymnasium.spaces.Box:
        """The scenario's action space."""

    @abc.abstractmethod
    def _network(self) -> networks.Network:
        """The road network (built or taken from the cache)."""

    @abc.abstractmethod
    def _observe(self, traffic: Traffic) -> np.ndarray:
        """The observation of the current traffic."""

    @abc.abstractmethod
    def _reward(self, traffic: Traffic, action: np.ndarray, crashed: bool) -> float:
        """The reward of the step that led to ``traffic``."""

    def _choose_loop(self) -> str:
        """The loop this episode runs on (one per network unless a subclass draws one)."""
        return next(iter(self._loops))

    def _apply_action(self, traffic: Traffic, action: np.ndarray) -> None:
        """Flow's acceleration application for the AV (action[0] is its acceleration)."""
        self._accelerate((AV_ID,), traffic.speed[[self.av]], action[:1])

    # --- simulation -------------------------------------------------------------------
    def _vtypes(self) -> tuple[VehicleType, ...]:
        """Flow's default vType for every car; Python-driven cars' SUMO model only bounds
        their speed (safe speed under speed mode 25)."""
        return VehicleType("human"), VehicleType("av")

    def _open(self) -> None:
        network = self._network()
        self.session = Session(network.path, self._vtypes(), self.sumo_seed, self.backend)
        reach = (self.layout.warmup + self.layout.horizon + 1) * STEP_LENGTH * 30.0
        for name, edges in network.loops.items():
            one_lap = sum(self.session.sumo.lane.getLength(f"{e}_0") for e in edges)
            length = self.session.add_loop(name, edges, repeats=math.ceil(reach / one_lap) + 2)
            self._lengths[name] = length
        self._loops = dict(network.loops)

    def _accelerate(self, ids: tuple[str, ...], speeds: np.ndarray, accels: np.ndarray) -> None:
        assert self.session is not None
        self.session.slow_down(ids, np.maximum(speeds + accels * STEP_LENGTH, 0.0))

    def _python_driven(self) -> int:
        """How many cars (the first ones in id order) the Python IDM drives."""
        if self.all_human:
            return len(self.ids)
        return self.layout.humans if self.layout.human_driver == "python" else 0

    def _advance(self, action: np.ndarray | None) -> bool:
        """Humans' accelerations, then the AV's action (None: SUMO drives it), one step."""
        assert self.session is not None and self.traffic is not None
        traffic = self.traffic
        driven = self._python_driven()
        if driven:
            v = traffic.speed[:driven]
            v_lead = np.array(
                [np.nan if k is None else traffic.speed[k] for k in traffic.leader[:driven]]
            )
            h = traffic.gap[:driven] + self._vtypes()[0].min_gap
            self._accelerate(
                self.ids[:driven], v, self.idm.accel(v, v_lead, h, self.np_random, STEP_LENGTH)
            )
        if action is not None and not self.all_human:
            self._apply_action(traffic, action)
        crashed = self.session.step()
        self.traffic = self.session.traffic(self.ids)
        return crashed

    def _placements(self, loop: str) -> list[tuple[str, str, str, float, int]]:
        """Cars evenly spaced over the loop minus ``bunching``, lanes taken in turn (Flow's
        uniform start); a position inside a junction moves to the next edge's start."""
        assert self.session is not None
        lanes, n = self.layout.lanes, len(self.ids)
        spacing = (self._lengths[loop] - self.layout.bunching) / math.ceil(n / lanes)
        cars = []
        for k, car in enumerate(self.ids):
            route, position = self.session.start_edge(loop, (k // lanes) * spacing)
            cars.append((car, route, "av" if car == AV_ID else "human", position, k % lanes))
        return cars

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Re-place every car at rest (no SUMO restart), then run the warmup steps."""
        if seed is None:
            seed, self._first_seed = self._first_seed, None
        else:
            self._first_seed = None
        super().reset(seed=seed)
        if self.session is None:
            self._open()
        assert self.session is not None
        self.session.remove_all()
        loop = self._choose_loop()
        self.loop_length = self._lengths[loop]
        self.session.insert(
            self._placements(loop),
            {"human": SPEED_MODE_RIGHT_OF_WAY, "av": SPEED_MODE_RIGHT_OF_WAY},
            {"human": LANE_CHANGE_NO_LC_SAFE, "av": LANE_CHANGE_AV},
        )
        self.traffic = self.session.traffic(self.ids)
        for _ in range(self.layout.warmup):
            self._advance(None)
        self._steps = 0
        return self._observe(self.traffic), {"loop": loop, "length": self.loop_length}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One RL step of 0.1 s; the action is clipped to the action space first (Flow)."""
        if self.traffic is None:
            raise RuntimeError("call reset() before step()")
        action = np.clip(
            np.asarray(action, dtype=np.float64).reshape(self.action_space.shape),
            self.action_space.low,
            self.action_space.high,
        )
        if self.all_human:
            action = np.zeros_like(action)
        crashed = self._advance(action)
        self._steps += 1
        reward = self._reward(self.traffic, action, crashed)
        truncated = self._steps >= self.layout.horizon
        return self._observe(self.traffic), reward, crashed, truncated, {"crashed": crashed}

    def close(self) -> None:
        """Stop this env's SUMO simulation (releasing the process's guard)."""
        if self.session is not None:
            self.session.close()
            self.session = None
            self.traffic = None
