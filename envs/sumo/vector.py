"""Several SUMO environments at once, one process each (libsumo allows one per process)."""

from __future__ import annotations

import functools
from typing import Any

import gymnasium

from .registration import register_sumo_envs


def _make(env_id: str, kwargs: dict[str, Any]) -> gymnasium.Env:
    register_sumo_envs()
    return gymnasium.make(env_id, **kwargs)


def make_vec_env(
    env_id: str, n: int, seed: int = 0, context: str = "spawn", **kwargs: Any
) -> gymnasium.vector.AsyncVectorEnv:
    """``n`` copies of ``env_id`` in ``n`` worker processes, seeded ``seed``, ``seed + 1``, ...

    SUMO never starts in the calling process: gymnasium builds one throw-away env in the
    parent to read the spaces, and the SUMO envs start their simulation only on reset (in
    the workers). Copy k's first reset without a seed uses ``seed + k``.
    """
    fns = [functools.partial(_make, env_id, {**kwargs, "seed": seed + k}) for k in range(n)]
    return gymnasium.vector.AsyncVectorEnv(fns, context=context)
