"""Driving an environment from an IR policy alone (no torch involved)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from ..ir import Policy, evaluate
from .environments import make_env
from .errors import TrainError


def check_fits(policy: Policy, env: gym.Env) -> None:
    """TrainError unless the policy's inputs/outputs match the environment's spaces."""
    n_obs = int(np.prod(env.observation_space.shape or (0,)))
    if len(policy.inputs) != n_obs:
        raise TrainError(f"the policy has {len(policy.inputs)} inputs but the environment's "
                         f"observations have {n_obs} numbers")
    space = env.action_space
    if policy.is_discrete:
        if not isinstance(space, gym.spaces.Discrete) or int(space.n) != len(policy.actions or ()):
            raise TrainError(f"the policy has {len(policy.actions or ())} discrete actions, "
                             f"the environment's action space is {space}")
    elif not isinstance(space, gym.spaces.Box) or space.shape != (len(policy.outputs),):
        raise TrainError(f"the policy has {len(policy.outputs)} continuous outputs, the "
                         f"environment's action space is {space}")


Act = Callable[[np.ndarray], Any]


def run_episodes(env_id: str, act: Act, episodes: int, seed: int = 0,
                 check: Policy | None = None) -> list[float]:
    """The return of each of ``episodes`` episodes (reset seeds seed, seed+1, ...) when
    ``act`` maps each raw observation to the action; ``check`` is a policy whose shape
    must fit the environment."""
    if episodes < 1:
        raise TrainError(f"episodes must be at least 1, got {episodes}")
    env = make_env(env_id)
    if check is not None:
        check_fits(check, env)
    returns = []
    try:
        for episode in range(episodes):
            obs, _ = env.reset(seed=seed + episode)
            total, done = 0.0, False
            while not done:
                obs, reward, terminated, truncated, _ = env.step(act(obs))
                total += float(reward)
                done = terminated or truncated
            returns.append(total)
    finally:
        env.close()
    return returns


def rollout(policy: Policy, env_id: str, episodes: int, seed: int = 0) -> list[float]:
    """Episode returns with actions from the reference evaluator on the raw observation."""

    def act(obs: np.ndarray) -> Any:
        action = evaluate(policy, np.asarray(obs, dtype=np.float64).reshape(-1))
        return action if policy.is_discrete else np.asarray(action, dtype=np.float32)

    return run_episodes(env_id, act, episodes, seed, check=policy)
