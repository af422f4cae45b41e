"""Gymnasium environments with feature schemas (docs/architecture.md), registered on import.

Every ``icct/...`` environment exposes ``env.unwrapped.schema`` (an ``envs.schemas.Schema``:
IR inputs, one per observation entry, in order, and IR outputs for a Box action space or
action names for a Discrete one). Importing this package is light: the
simulators (highway-env, MuJoCo, Box2D, libsumo) are imported when an environment is made.
"""

from __future__ import annotations

import gymnasium

from .schemas import SCHEMAS, Schema
from .sumo.registration import register_sumo_envs

__all__ = ["ENV_IDS", "Schema", "schema_for", "schema_of"]

_OWN: dict[str, tuple[str, int, dict[str, object]]] = {
    "icct/LaneKeeping-v0": ("envs.lane_keeping:LaneKeeping", 200, {}),
    "icct/LaneKeeping500-v0": ("envs.lane_keeping:LaneKeeping", 500, {}),
    "icct/InvertedPendulum-v5": ("envs.classic:InvertedPendulum", 1000, {}),
    "icct/LunarLanderContinuous-v3": ("envs.classic:LunarLanderContinuous", 1000, {}),
}


def _register() -> None:
    for env_id, (entry_point, steps, kwargs) in _OWN.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id, entry_point=entry_point, max_episode_steps=steps, kwargs=kwargs
            )
    register_sumo_envs()


_register()

ENV_IDS: tuple[str, ...] = tuple(i for i in gymnasium.registry if i.startswith("icct/"))


def schema_of(env: gymnasium.Env) -> Schema | None:
    """The schema ``env`` carries (through any wrappers), or None when it has none."""
    base = env.unwrapped
    schema = getattr(base, "schema", None)
    if isinstance(schema, Schema):
        return schema
    spec = getattr(base, "spec", None)
    return SCHEMAS.get(spec.id) if spec is not None else None


def schema_for(env_id: str) -> Schema | None:
    """The schema of ``env_id``: Gymnasium's own ids from the table in ``envs.schemas``,
    any other id by making the environment once and reading it (None if it has none).
    ValueError naming the id when Gymnasium cannot make it."""
    if env_id in SCHEMAS:
        return SCHEMAS[env_id]
    try:
        env = gymnasium.make(env_id)
    except gymnasium.error.Error as exc:
        raise ValueError(f"cannot make environment {env_id!r}: {exc}") from None
    except ImportError as exc:
        raise ValueError(f"environment {env_id!r} needs a missing package: {exc}") from None
    try:
        return schema_of(env)
    finally:
        env.close()
