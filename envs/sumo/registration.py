"""Gymnasium registration of the SUMO traffic scenarios (imports neither libsumo nor traci).

``envs/__init__.py`` calls :func:`register_sumo_envs`; SUMO itself is imported only when an
environment is constructed. ``max_episode_steps`` is each scenario's horizon: warmup steps
run inside ``reset`` and are not counted.
"""

from __future__ import annotations

import gymnasium

ENTRY_POINTS: dict[str, tuple[str, int]] = {
    "icct/Ring-v0": ("envs.sumo.ring:WaveAttenuationRingEnv", 3000),
    "icct/RingAccel-v0": ("envs.sumo.ring:AccelRingEnv", 750),
    "icct/MultiLaneRing-v0": ("envs.sumo.ring:MultiLaneRingEnv", 1500),
    "icct/FigureEight-v0": ("envs.sumo.figure_eight:FigureEightEnv", 1500),
    "icct/FigureEightAccel-v0": ("envs.sumo.figure_eight:FigureEightAccelEnv", 1500),
}


def register_sumo_envs() -> None:
    """Register the five SUMO ids with gymnasium; ids already registered are left alone."""
    for env_id, (entry_point, horizon) in ENTRY_POINTS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point, max_episode_steps=horizon)
