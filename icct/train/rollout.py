"""Driving an environment from an IR policy alone (no torch involved).

``rollout`` gives the episode returns; ``record`` also keeps every step (the observation,
the deployed output, the leaf, and whether the observation lay inside the policy's declared
domain, where its verified properties hold). Both refuse a policy whose inputs do not match
the environment: the number of observation entries, the action space and, when the
environment carries a schema, the input names in order.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from ..ir import Policy, evaluate, in_domain, leaf_index
from .environments import make_env
from .errors import TrainError


def check_fits(policy: Policy, env: gym.Env) -> None:
    """TrainError unless the policy's inputs/outputs match the environment's spaces."""
    n_obs = int(np.prod(env.observation_space.shape or (0,)))
    if len(policy.inputs) != n_obs:
        raise TrainError(
            f"the policy has {len(policy.inputs)} inputs but the environment's "
            f"observations have {n_obs} numbers"
        )
    space = env.action_space
    if policy.is_discrete:
        if not isinstance(space, gym.spaces.Discrete) or int(space.n) != len(policy.actions or ()):
            raise TrainError(
                f"the policy has {len(policy.actions or ())} discrete actions, "
                f"the environment's action space is {space}"
            )
    elif not isinstance(space, gym.spaces.Box) or space.shape != (len(policy.outputs),):
        raise TrainError(
            f"the policy has {len(policy.outputs)} continuous outputs, the "
            f"environment's action space is {space}"
        )


def check_names(policy: Policy, env: gym.Env, env_id: str) -> None:
    """TrainError unless the policy's input names are the environment's schema names, in
    order (a swapped or renamed input would silently feed one quantity as another).
    Environments without a schema have no names to compare."""
    from envs import schema_of

    schema = schema_of(env)
    if schema is None:
        return
    expected = tuple(inp.name for inp in schema.inputs)
    if policy.input_names != expected:
        raise TrainError(
            f"the policy's inputs ({', '.join(policy.input_names)}) are not the "
            f"observation of {env_id} ({', '.join(expected)}), in that order"
        )


Act = Callable[[np.ndarray], Any]


def run_episodes(
    env_id: str, act: Act, episodes: int, seed: int = 0, check: Policy | None = None
) -> list[float]:
    """The return of each of ``episodes`` episodes (reset seeds seed, seed+1, ...) when
    ``act`` maps each raw observation to the action; ``check`` is a policy whose shape
    (and, where the environment has a schema, input names) must fit the environment."""
    returns: list[float] = []
    _drive(env_id, act, episodes, seed, check, lambda *_: None, returns)
    return returns


def _drive(
    env_id: str,
    act: Act,
    episodes: int,
    seed: int,
    check: Policy | None,
    on_step: Callable[[int, int, np.ndarray, float], None],
    returns: list[float],
) -> None:
    if episodes < 1:
        raise TrainError(f"episodes must be at least 1, got {episodes}")
    env = make_env(env_id)
    try:
        if check is not None:
            check_fits(check, env)
            check_names(check, env, env_id)
        for episode in range(episodes):
            obs, _ = env.reset(seed=seed + episode)
            total, done, step = 0.0, False, 0
            while not done:
                x = np.asarray(obs, dtype=np.float64).reshape(-1)
                obs, reward, terminated, truncated, _ = env.step(act(obs))
                on_step(episode, step, x, float(reward))
                total += float(reward)
                done = terminated or truncated
                step += 1
            returns.append(total)
    finally:
        env.close()


def _actor(policy: Policy) -> Act:
    def act(obs: np.ndarray) -> Any:
        action = evaluate(policy, np.asarray(obs, dtype=np.float64).reshape(-1))
        return action if policy.is_discrete else np.asarray(action, dtype=np.float32)

    return act


def rollout(policy: Policy, env_id: str, episodes: int, seed: int = 0) -> list[float]:
    """Episode returns with actions from the reference evaluator on the raw observation."""
    return run_episodes(env_id, _actor(policy), episodes, seed, check=policy)


@dataclass
class Trace:
    """Every step of some episodes driven by one policy, as parallel arrays."""

    policy: Policy
    env_id: str
    seed: int
    returns: list[float] = field(default_factory=list)
    episode: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    step: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    inputs: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # (T, n) float64
    outputs: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # (T, m); (T,) discrete
    reward: np.ndarray = field(default_factory=lambda: np.zeros(0))
    leaf: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    in_domain: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    @property
    def steps(self) -> int:
        return int(self.step.shape[0])

    @property
    def outside(self) -> int:
        """Steps whose observation lay outside the declared domain."""
        return int((~self.in_domain).sum())

    def leaf_visits(self) -> dict[int, int]:
        """Steps spent in each leaf (every leaf of the policy, visited or not)."""
        counts = dict.fromkeys(self.policy.leaf_ids(), 0)
        for leaf, n in zip(*np.unique(self.leaf, return_counts=True), strict=True):
            counts[int(leaf)] = int(n)
        return counts

    def summary(self) -> dict[str, Any]:
        """Returns, domain share and leaf coverage, as JSON values."""
        visits = self.leaf_visits()
        mean = sum(self.returns) / len(self.returns)
        return {
            "env": self.env_id,
            "seed": self.seed,
            "episodes": len(self.returns),
            "returns": list(self.returns),
            "mean_return": mean,
            "steps": self.steps,
            "steps_outside_domain": self.outside,
            "share_inside_domain": (self.steps - self.outside) / self.steps if self.steps else 1.0,
            "leaf_visits": {str(k): v for k, v in visits.items()},
            "leaves_visited": sum(v > 0 for v in visits.values()),
            "leaves": len(visits),
        }

    def csv(self) -> str:
        """One row per step: episode, step, the inputs, the outputs (or the action), the
        reward, the leaf and whether the input was in the declared domain. Numbers are
        written as shortest round-trip decimals, so reading them back gives the doubles."""
        p = self.policy
        outs = ["action"] if p.is_discrete else list(p.output_names)
        header = ["episode", "step", *p.input_names, *outs, "reward", "leaf", "in_domain"]
        lines = [",".join(_csv_cell(h) for h in header)]
        for t in range(self.steps):
            if p.actions is not None:  # discrete
                out_cells = [_csv_cell(p.actions[int(self.outputs[t])])]
            else:
                out_cells = [_number(v) for v in self.outputs[t]]
            cells = [
                str(int(self.episode[t])),
                str(int(self.step[t])),
                *(_number(v) for v in self.inputs[t]),
                *out_cells,
                _number(self.reward[t]),
                str(int(self.leaf[t])),
                "true" if self.in_domain[t] else "false",
            ]
            lines.append(",".join(cells))
        return "\n".join(lines) + "\n"


def _number(v: float) -> str:
    v = float(v)
    return (
        repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    )


def _csv_cell(text: str) -> str:
    """A CSV field (RFC 4180 quoting), with a leading =, +, - or @ neutralised so that a
    spreadsheet does not take a name from the policy file for a formula."""
    if text[:1] in ("=", "+", "-", "@"):
        text = "'" + text
    if any(ch in text for ch in ',"\r\n'):
        text = '"' + text.replace('"', '""') + '"'
    return text


def record(policy: Policy, env_id: str, episodes: int, seed: int = 0) -> Trace:
    """Drive ``env_id`` with the reference evaluator for ``episodes`` episodes (reset seeds
    seed, seed+1, ...) and keep every step. The same actions as ``rollout``."""
    act = _actor(policy)
    rows: list[tuple[int, int, np.ndarray, float]] = []
    trace = Trace(policy, env_id, seed)
    _drive(
        env_id,
        act,
        episodes,
        seed,
        policy,
        lambda e, s, x, r: rows.append((e, s, x, r)),
        trace.returns,
    )
    n = len(policy.inputs)
    X = np.array([r[2] for r in rows], dtype=np.float64).reshape(-1, n)
    trace.episode = np.array([r[0] for r in rows], dtype=np.intp)
    trace.step = np.array([r[1] for r in rows], dtype=np.intp)
    trace.inputs = X
    trace.reward = np.array([r[3] for r in rows], dtype=np.float64)
    if len(rows):
        trace.outputs = np.asarray(evaluate(policy, X))
        trace.leaf = np.asarray(leaf_index(policy, X), dtype=np.intp)
        trace.in_domain = np.asarray(in_domain(policy, X), dtype=bool)
    else:
        trace.outputs = np.zeros((0,) if policy.is_discrete else (0, len(policy.outputs)))
    return trace
