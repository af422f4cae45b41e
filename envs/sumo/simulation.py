"""The process's one SUMO simulation: start/close with a guard, vehicle insertion, state reads.

libsumo runs SUMO inside this process, and a second ``libsumo.start`` silently replaces the
first, so at most one :class:`Session` may be open per process; opening another raises. The
same class drives SUMO through traci (a socket to a ``sumo`` subprocess) for comparison.
"""

from __future__ import annotations

import hashlib
import importlib
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np

STEP_LENGTH = 0.1
# Flow's flags, plus: collisions are reported but leave the cars in place (the episode ends
# on a crash anyway, and the final observation still sees every car).
SUMO_FLAGS = (
    "--step-length",
    str(STEP_LENGTH),
    "--no-step-log",
    "true",
    "--time-to-teleport",
    "-1",
    "--collision.check-junctions",
    "true",
    "--collision.action",
    "warn",
    "--no-warnings",
    "true",
)
PENDING_SENTINEL = -1073741824  # what libsumo returns for attributes of a vehicle not inserted

_active: Session | None = None


def active_session() -> Session | None:
    """The simulation open in this process, if any."""
    return _active


def sumo_module(backend: str = "libsumo") -> ModuleType:
    """Import ``libsumo`` or ``traci``, naming the wheel to install when it is missing."""
    try:
        return importlib.import_module(backend)
    except ImportError as error:
        raise ImportError(
            f"the SUMO environments need {backend}: pip install eclipse-sumo==1.28.0 "
            f"{backend}==1.28.0 sumolib==1.28.0"
        ) from error


@dataclass(frozen=True)
class VehicleType:
    """A vType: Flow's SUMO car-following defaults unless a scenario says otherwise."""

    id: str
    car_follow_model: str = "IDM"
    accel: float = 2.6
    decel: float = 7.5
    tau: float = 1.0
    min_gap: float = 2.5
    length: float = 5.0
    max_speed: float = 30.0
    delta: float = 4.0

    def xml(self) -> str:
        # speedDev 0: SUMO's RNG is not reseeded by a remove-and-re-add reset.
        return (
            f'  <vType id="{self.id}" carFollowModel="{self.car_follow_model}" '
            f'accel="{self.accel}" decel="{self.decel}" tau="{self.tau}" '
            f'minGap="{self.min_gap}" length="{self.length}" maxSpeed="{self.max_speed}" '
            f'speedDev="0" sigma="0" delta="{self.delta}"/>\n'
        )


@dataclass(frozen=True)
class Traffic:
    """Every vehicle's state after a step, in the order of ``ids`` (sorted by id)."""

    ids: tuple[str, ...]
    speed: np.ndarray
    position: np.ndarray  # distance along the loop from its start, in [0, length)
    lane: np.ndarray
    leader: tuple[int | None, ...]  # index into ids of the car ahead in the same lane
    gap: np.ndarray  # bumper-to-bumper minus the follower's minGap (SUMO's leader gap)

    @property
    def followers(self) -> tuple[int | None, ...]:
        """The car behind each car, by inverting the leader map (getFollower misses cars
        across the route's origin)."""
        behind: list[int | None] = [None] * len(self.ids)
        for follower, leader in enumerate(self.leader):
            if leader is not None and leader != follower:
                behind[leader] = follower
        return tuple(behind)


def _vtypes_file(directory: Path, vtypes: tuple[VehicleType, ...]) -> Path:
    """The vTypes as an additional file named by its content (written once, atomically)."""
    text = "<additional>\n" + "".join(v.xml() for v in vtypes) + "</additional>\n"
    path = directory / f"vtypes-{hashlib.sha256(text.encode()).hexdigest()[:16]}.add.xml"
    if not path.exists():
        partial = path.with_suffix(f".{os.getpid()}.tmp")
        partial.write_text(text)
        os.replace(partial, path)
    return path


class Session:
    """One running SUMO simulation of a network, with this process's guard held."""

    def __init__(
        self, net: Path, vtypes: tuple[VehicleType, ...], seed: int = 0, backend: str = "libsumo"
    ) -> None:
        global _active
        if _active is not None:
            raise RuntimeError(
                "a SUMO simulation is already running in this process (libsumo allows one): "
                "close the first environment, or run several with envs.sumo.make_vec_env, "
                "which gives each its own process"
            )
        self.sumo = sumo_module(backend)
        self.tc = self.sumo.constants
        additional = _vtypes_file(net.parent, vtypes)
        binary = str(Path(sys.executable).with_name("sumo"))
        self.sumo.start(
            [binary, "-n", str(net), "-a", str(additional), "--seed", str(seed), *SUMO_FLAGS]
        )
        _active = self
        self._offsets: dict[str, float] = {}
        self._spans: dict[str, list[tuple[str, float, float]]] = {}

    def close(self) -> None:
        """Stop SUMO and release the guard."""
        global _active
        if _active is self:
            self.sumo.close()
            _active = None

    def add_loop(self, name: str, edges: tuple[str, ...], repeats: int) -> float:
        """Routes round one loop (one per start edge) and the lane offsets; its length.

        The length and offsets are the lane lengths SUMO built, internal junction lanes
        included (followed through ``lane.getLinks``).
        """
        lane_api = self.sumo.lane
        lanes = self.sumo.edge.getLaneNumber(edges[0])
        offset = 0.0
        self._spans[name] = []
        for k, edge in enumerate(edges):
            for index in range(lanes):
                self._offsets[f"{edge}_{index}"] = offset
            self.sumo.route.add(f"{name}:{edge}", list(edges[k:] + edges[:k]) * repeats)
            lane = f"{edge}_0"
            self._spans[name].append((edge, offset, lane_api.getLength(lane)))
            offset += lane_api.getLength(lane)
            following = f"{edges[(k + 1) % len(edges)]}_0"
            link = next(link for link in lane_api.getLinks(lane) if link[0] == following)
            internal = link[4]
            while internal:
                for index in range(lanes):
                    self._offsets[f"{internal[: internal.rfind('_')]}_{index}"] = offset
                offset += lane_api.getLength(internal)
                internal = lane_api.getLinks(internal)[0][4]
        return offset

    def start_edge(self, loop: str, position: float) -> tuple[str, float]:
        """The route and position on its first edge of a car ``position`` along a loop; a
        position on a junction's internal lane moves on to the next edge's start."""
        spans = self._spans[loop]
        for k in range(len(spans) - 1, -1, -1):
            edge, start, length = spans[k]
            if position >= start:
                if position - start < length:
                    return f"{loop}:{edge}", position - start
                return f"{loop}:{spans[(k + 1) % len(spans)][0]}", 0.0
        raise ValueError(f"position {position} is before the loop's start")

    def insert(
        self,
        cars: list[tuple[str, str, str, float, int]],
        speed_modes: dict[str, int],
        lane_change_modes: dict[str, int],
    ) -> None:
        """Add (id, route, vtype, position on first edge, lane) cars, one step to insert them,
        then set each one's speed and lane-change modes (by vtype) and subscribe to its state.

        Raises when any car was left pending (too small a gap), instead of reading SUMO's
        sentinel values for it later.
        """
        vehicle = self.sumo.vehicle
        for car_id, route, vtype, position, lane in cars:
            vehicle.add(
                car_id,
                route,
                vtype,
                depart="now",
                departPos=f"{position:.6f}",
                departSpeed="0",
                departLane=str(lane),
            )
        self.sumo.simulationStep()
        pending = self.sumo.simulation.getPendingVehicles()
        if pending:
            raise RuntimeError(
                f"SUMO left {len(pending)} cars pending (not inserted): "
                f"{', '.join(pending)}; give them larger gaps"
            )
        tc = self.tc
        for car_id, _, vtype, _, _ in cars:
            vehicle.setSpeedMode(car_id, speed_modes[vtype])
            vehicle.setLaneChangeMode(car_id, lane_change_modes[vtype])
            vehicle.subscribe(
                car_id, [tc.VAR_SPEED, tc.VAR_LANE_ID, tc.VAR_LANEPOSITION, tc.VAR_LANE_INDEX]
            )
            vehicle.subscribeLeader(car_id, 10_000.0)

    def remove_all(self) -> None:
        """Take every car off the network (a reset re-adds them)."""
        for car_id in self.sumo.vehicle.getIDList():
            self.sumo.vehicle.remove(car_id)

    def traffic(self, ids: tuple[str, ...]) -> Traffic:
        """The subscribed state of cars ``ids``; raises if one has left the simulation."""
        tc = self.tc
        results = self.sumo.vehicle.getAllSubscriptionResults()
        try:
            rows = [results[car] for car in ids]
        except KeyError as error:
            raise RuntimeError(f"car {error} has left the simulation") from None
        index = {car: k for k, car in enumerate(ids)}
        offsets = self._offsets
        speed, position, lane, leader, gap = [], [], [], [], []
        for row in rows:
            speed.append(row[tc.VAR_SPEED])
            position.append(offsets[row[tc.VAR_LANE_ID]] + row[tc.VAR_LANEPOSITION])
            lane.append(row[tc.VAR_LANE_INDEX])
            lead = row[tc.VAR_LEADER]
            if lead and lead[0]:
                leader.append(index.get(lead[0]))
                gap.append(lead[1])
            else:
                leader.append(None)
                gap.append(math.inf)
        if PENDING_SENTINEL in speed:
            raise RuntimeError("SUMO returned its pending-vehicle sentinel for a car's speed")
        return Traffic(
            ids=ids,
            speed=np.array(speed),
            position=np.array(position),
            lane=np.array(lane),
            leader=tuple(leader),
            gap=np.array(gap),
        )

    def slow_down(self, ids: tuple[str, ...], speeds: np.ndarray) -> None:
        """Flow's acceleration application: reach each speed within 1 ms (slowDown)."""
        for car_id, speed in zip(ids, speeds, strict=True):
            self.sumo.vehicle.slowDown(car_id, float(speed), 1e-3)

    def change_lane(self, car_id: str, lane: int) -> None:
        """Ask SUMO to move a car to lane ``lane`` (and stay there)."""
        self.sumo.vehicle.changeLane(car_id, lane, 100000.0)

    def step(self) -> bool:
        """Advance one step; True if a collision or teleport happened in it (a crash)."""
        self.sumo.simulationStep()
        simulation = self.sumo.simulation
        return (
            simulation.getCollidingVehiclesNumber() > 0
            or simulation.getStartingTeleportNumber() > 0
        )
