"""Making Gymnasium environments (``icct/...`` ids included) with one clear error for a bad id."""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym

import envs  # noqa: F401  (registers the icct/... environments)

from .errors import TrainError


def make_env(env_id: str, **kwargs: Any) -> gym.Env:
    """``gym.make(env_id)``; TrainError naming the id when Gymnasium cannot make it."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        return gym.make(env_id, **kwargs)
    except gym.error.Error as exc:
        raise TrainError(f"unknown environment {env_id!r}: {exc}") from None
    except ImportError as exc:
        raise TrainError(f"environment {env_id!r} needs a missing package: {exc}") from None
