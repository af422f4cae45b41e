"""IR policies from trained SB3 agents, named by the environment's schema."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv

from envs import schema_for, schema_of

from ..ir import Input, Output, Policy, Transform
from ..models import ICCT, IDCT, to_policy
from .errors import TrainError


def tree_of(agent: BaseAlgorithm) -> ICCT | IDCT:
    """The tree inside an SB3 agent made by ``make_sac`` or ``make_ppo``."""
    tree = (
        getattr(agent.actor, "tree", None)
        if isinstance(agent, SAC)
        else getattr(agent.policy.action_net, "tree", None)
        if isinstance(agent, PPO)
        else None
    )
    if isinstance(tree, ICCT | IDCT):
        return tree
    raise TrainError("this agent has no ICCT/IDCT tree (not made by icct's SAC or PPO)")


def _bound(value: float) -> float | None:
    return float(value) if abs(value) != float("inf") else None


def export_agent(
    agent: BaseAlgorithm,
    env_id: str,
    *,
    name: str | None = None,
    metadata: dict[str, Any] | None = None,
) -> Policy:
    """The deployed policy of ``agent`` as IR: SAC's squashed Gaussian deploys
    ``tanh_affine`` onto the action box; names and domains come from the schema of the
    agent's environment, else of ``env_id`` (the observation space's bounds and x0../y0..
    when there is none)."""
    tree = tree_of(agent)
    vec_env = agent.get_env()
    known = schema_of(vec_env.envs[0]) if isinstance(vec_env, DummyVecEnv) else schema_for(env_id)
    obs_space, act_space = agent.observation_space, agent.action_space
    if known is not None:
        inputs: list[Input] = list(known.inputs)
    else:
        assert isinstance(obs_space, gym.spaces.Box)  # the icct trees read flat vectors
        lows, highs = obs_space.low.reshape(-1), obs_space.high.reshape(-1)
        inputs = [
            Input(f"x{i}", low=_bound(lo), high=_bound(hi))
            for i, (lo, hi) in enumerate(zip(lows, highs, strict=True))
        ]
    meta = {"env": env_id, "algo": type(agent).__name__.lower(), **(metadata or {})}
    label = name or env_id.rsplit("/", 1)[-1].lower().replace("-", "_")
    if isinstance(tree, IDCT):
        assert isinstance(act_space, gym.spaces.Discrete)
        actions = known.actions if known is not None and known.actions else None
        return to_policy(tree, name=label, inputs=inputs, actions=actions, metadata=meta)
    assert isinstance(act_space, gym.spaces.Box)
    outputs = (
        list(known.outputs)
        if known is not None and known.outputs
        else [Output(f"y{j}") for j in range(tree.n_outputs)]
    )
    # One transform per output: the action box can differ per dimension.
    lows, highs = act_space.low.astype(float), act_space.high.astype(float)
    outputs = [
        Output(o.name, o.unit, Transform("tanh_affine", float(lo), float(hi)), o.description)
        for o, lo, hi in zip(outputs, lows, highs, strict=True)
    ]
    return to_policy(tree, name=label, inputs=inputs, outputs=outputs, metadata=meta)
