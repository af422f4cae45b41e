"""Experts to distill: a stable-baselines3 model file, or a Python function obs -> action.

An SB3 model file (``model.save``: a zip with ``data`` and ``policy.pth``) is read without
unpickling anything. SB3's own ``load`` unpickles (cloudpickle) every setting it could not
store as JSON (the policy class, the spaces, schedules, a custom activation function), which
runs whatever code the file carries. Here the network weights are read as tensors only
(``torch.load(weights_only=True)``, as SB3 does) and the pickled settings are rebuilt from
the plain-text description SB3 stores beside each of them: the policy class must be one of
SB3's MLP policies (SAC, TD3, PPO, A2C, DQN) or icct's tree policies, the spaces Box or
Discrete, and a pickled policy setting a known torch activation or SB3's flatten extractor.
Anything else is refused with a message naming it.

``module:function`` imports the named module (the user's own code, named on the command
line) and calls the function on each raw observation (a float64 vector).
"""

from __future__ import annotations

import importlib
import json
import re
import sys
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.dqn.policies import DQNPolicy
from stable_baselines3.sac.policies import SACPolicy
from stable_baselines3.td3.policies import TD3Policy
from torch import nn

from .errors import TrainError
from .ppo import IDCTPolicy
from .sac import ICCTSACPolicy

# (module, class) as SB3's text description of the pickled policy class names them.
POLICIES: dict[tuple[str, str], type[BasePolicy]] = {
    ("stable_baselines3.sac.policies", "SACPolicy"): SACPolicy,
    ("stable_baselines3.td3.policies", "TD3Policy"): TD3Policy,
    ("stable_baselines3.common.policies", "ActorCriticPolicy"): ActorCriticPolicy,
    ("stable_baselines3.dqn.policies", "DQNPolicy"): DQNPolicy,
    ("icct.train.sac", "ICCTSACPolicy"): ICCTSACPolicy,
    ("icct.train.ppo", "IDCTPolicy"): IDCTPolicy,
}
ACTIVATIONS = (
    "ReLU",
    "Tanh",
    "ELU",
    "LeakyReLU",
    "GELU",
    "SiLU",
    "Sigmoid",
    "Softplus",
    "Identity",
    "Mish",
    "SELU",
    "CELU",
    "Hardtanh",
)
_CLASS_TEXT = re.compile(r"<class '([\w.]+)'>$")
_INIT_TEXT = re.compile(r"<function (\w+)\.__init__ at ")
# Settings a policy takes that only matter for training it (never done here).
_TRAINING_ONLY = ("optimizer_class", "optimizer_kwargs")


class ExpertError(TrainError):
    """An expert that cannot be read or does not fit the environment."""


@dataclass
class Expert:
    """An expert policy: ``act`` maps a (B, n) float64 batch of raw observations to (B, d)
    actions (continuous) or (B,) action indices (discrete); ``q_values`` (B, actions) when it
    has a Q-function (for VIPER's weights); ``describe`` says what it is."""

    act: Callable[[np.ndarray], np.ndarray]
    describe: str
    discrete: bool
    q_values: Callable[[np.ndarray], np.ndarray] | None = None


def _parse_array(text: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    if not isinstance(text, str):
        raise ExpertError(f"cannot read the {what} of the expert's space: {text!r}")
    try:
        values = np.array(text.replace("[", " ").replace("]", " ").split(), dtype=np.float64)
        return values.reshape(shape)
    except ValueError as exc:
        raise ExpertError(f"cannot read the {what} of the expert's space: {exc}") from None


def _space(entry: Any, which: str) -> gym.spaces.Space:
    """A Box or Discrete space rebuilt from SB3's text description of the pickled one."""
    kind = entry.get(":type:", "") if isinstance(entry, dict) else ""
    try:
        if kind == "<class 'gymnasium.spaces.box.Box'>":
            shape = tuple(int(n) for n in entry["_shape"])
            dtype = np.dtype(entry["dtype"])
            low = _parse_array(entry["low"], shape, "low bound").astype(dtype)
            high = _parse_array(entry["high"], shape, "high bound").astype(dtype)
            return gym.spaces.Box(low, high, shape, dtype)
        if kind == "<class 'gymnasium.spaces.discrete.Discrete'>":
            return gym.spaces.Discrete(int(entry["n"]), start=int(entry.get("start", 0)))
    except (KeyError, TypeError, ValueError) as exc:
        raise ExpertError(f"cannot read the expert's {which} space: {exc}") from None
    raise ExpertError(
        f"the expert's {which} space is {kind or 'missing'}; icct distills "
        f"from Box or Discrete spaces"
    )


def _policy_class(entry: Any) -> type[BasePolicy]:
    module = entry.get("__module__") if isinstance(entry, dict) else None
    init = _INIT_TEXT.match(str(entry.get("__init__", ""))) if isinstance(entry, dict) else None
    key = (str(module), init.group(1) if init else "?")
    if key not in POLICIES:
        known = ", ".join(sorted({name for _, name in POLICIES}))
        raise ExpertError(
            f"the expert's policy class is {key[0]}.{key[1]}; icct reads "
            f"{known} (SB3's MlpPolicy of SAC, TD3, PPO, A2C and DQN)"
        )
    return POLICIES[key]


def _setting(name: str, value: Any) -> Any:
    """A policy setting from its JSON value or SB3's text for a pickled one."""
    if not isinstance(value, str):
        return value
    match = _CLASS_TEXT.match(value)
    if match and name == "activation_fn":
        module, _, cls = match.group(1).rpartition(".")
        if module.startswith("torch.nn.modules") and cls in ACTIVATIONS:
            return getattr(nn, cls)
    if (
        match
        and name == "features_extractor_class"
        and match.group(1) == "stable_baselines3.common.torch_layers.FlattenExtractor"
    ):
        from stable_baselines3.common.torch_layers import FlattenExtractor

        return FlattenExtractor
    if name in ("activation_fn", "features_extractor_class"):
        raise ExpertError(
            f"the expert's {name} is {value}; icct reads torch activations "
            f"({', '.join(ACTIVATIONS)}) and SB3's FlattenExtractor"
        )
    return value


def _policy_kwargs(entry: Any) -> dict[str, Any]:
    if entry is None:
        return {}
    if not isinstance(entry, dict):
        raise ExpertError(f"cannot read the expert's policy settings: {entry!r}")
    pickled = ":serialized:" in entry
    kwargs = {k: _setting(k, v) for k, v in entry.items() if not k.startswith(":")}
    if pickled and any(isinstance(v, str) and v.startswith("<") for v in kwargs.values()):
        bad = next(k for k, v in kwargs.items() if isinstance(v, str) and v.startswith("<"))
        raise ExpertError(
            f"the expert's policy setting {bad} is {kwargs[bad]}, which cannot "
            f"be read without unpickling it"
        )
    return {k: v for k, v in kwargs.items() if k not in _TRAINING_ONLY}


def load_sb3_policy(path: str | Path) -> tuple[BasePolicy, str]:
    """The policy of an SB3 model file, read without unpickling (module docstring), and the
    algorithm's name; ExpertError when the file is not one or uses something else."""
    path = Path(path)
    if not path.is_file():
        raise ExpertError(f"expert {str(path)!r} is neither a file nor module:function")
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            if not {"data", "policy.pth"} <= names:
                raise ExpertError(
                    f"{str(path)!r} is a zip file but not a stable-baselines3 "
                    f"model (no data and policy.pth in it)"
                )
            data = json.loads(archive.read("data").decode())
    except (zipfile.BadZipFile, OSError) as exc:
        raise ExpertError(
            f"{str(path)!r} is not a stable-baselines3 model file (a zip "
            f"written by model.save): {exc}"
        ) from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ExpertError(f"{str(path)!r} has an unreadable data entry: {exc}") from None
    if not isinstance(data, dict):
        raise ExpertError(f"{str(path)!r} has an unreadable data entry")
    cls = _policy_class(data.get("policy_class"))
    obs_space = _space(data.get("observation_space"), "observation")
    act_space = _space(data.get("action_space"), "action")
    kwargs = _policy_kwargs(data.get("policy_kwargs"))
    if cls is ActorCriticPolicy and "use_sde" in data:
        kwargs.setdefault("use_sde", bool(data["use_sde"]))
    # Every pickled entry gets a stand-in, so SB3's reader unpickles nothing.
    stand_ins = {k: None for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v}
    _, params, _ = load_from_zip_file(path, custom_objects=stand_ins, device="cpu")
    try:
        policy = cls(obs_space, act_space, lambda _: 0.0, **kwargs)
        policy.load_state_dict(params["policy"])  # type: ignore[arg-type]  # SB3 types it as a Tensor
    except (TypeError, ValueError, KeyError, RuntimeError) as exc:
        raise ExpertError(
            f"{str(path)!r}: cannot rebuild its {cls.__name__}: "
            f"{type(exc).__name__}: {str(exc).splitlines()[0]}"
        ) from None
    policy.set_training_mode(False)
    module = str(data["policy_class"].get("__module__"))
    algo = module.split(".")[1] if module.startswith("stable_baselines3.") else "icct"
    if algo == "common":
        algo = "ppo" if "clip_range" in data else "a2c"
    return policy, algo


def _check_sb3_spaces(policy: BasePolicy, env: gym.Env, path: str) -> None:
    obs, act = policy.observation_space, policy.action_space
    env_obs, env_act = env.observation_space, env.action_space
    if not isinstance(env_obs, gym.spaces.Box) or obs.shape != env_obs.shape:
        raise ExpertError(
            f"expert {path!r} takes observations of shape {obs.shape}, the "
            f"environment gives {env_obs}"
        )
    if isinstance(act, gym.spaces.Discrete) != isinstance(env_act, gym.spaces.Discrete):
        raise ExpertError(f"expert {path!r} acts in {act}, the environment in {env_act}")
    if isinstance(act, gym.spaces.Discrete):
        assert isinstance(env_act, gym.spaces.Discrete)  # same kind as act, checked above
        if act.n != env_act.n:
            raise ExpertError(f"expert {path!r} has {act.n} actions, the environment {env_act.n}")
        return
    assert isinstance(act, gym.spaces.Box) and isinstance(env_act, gym.spaces.Box)
    if act.shape != env_act.shape or not (
        np.array_equal(act.low, env_act.low) and np.array_equal(act.high, env_act.high)
    ):
        raise ExpertError(f"expert {path!r} acts in {act}, the environment in {env_act}")


def _sb3_expert(path: str, env: gym.Env) -> Expert:
    policy, algo = load_sb3_policy(path)
    _check_sb3_spaces(policy, env, path)
    discrete = isinstance(policy.action_space, gym.spaces.Discrete)

    def act(X: np.ndarray) -> np.ndarray:
        actions, _ = policy.predict(np.asarray(X, dtype=np.float32), deterministic=True)
        return np.asarray(actions)

    q_values = None
    if isinstance(policy, DQNPolicy):

        def q_values(X: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                return policy.q_net(torch.as_tensor(np.asarray(X, dtype=np.float32))).numpy()

    return Expert(act, f"{algo.upper()} model {path}", discrete, q_values)


def _import_function(spec: str) -> Callable[[np.ndarray], Any]:
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise ExpertError(f"expert {spec!r} is neither a file nor module:function")
    if "" not in sys.path and "." not in sys.path:  # a module in the current directory
        sys.path.insert(0, "")
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # the user's module may fail in any way on import
        raise ExpertError(
            f"cannot import {module_name!r} for expert {spec!r}: {type(exc).__name__}: {exc}"
        ) from None
    fn: Any = module
    for part in attr.split("."):
        fn = getattr(fn, part, None)
        if fn is None:
            raise ExpertError(f"module {module_name!r} has no {attr!r} (expert {spec!r})")
    if not callable(fn):
        raise ExpertError(f"expert {spec!r} is not callable")
    return fn


def _function_expert(spec: str, env: gym.Env) -> Expert:
    fn = _import_function(spec)
    space = env.action_space
    if not isinstance(space, gym.spaces.Discrete | gym.spaces.Box):
        raise ExpertError(f"icct distills into Box or Discrete action spaces, not {space}")
    discrete = isinstance(space, gym.spaces.Discrete)
    shape = () if isinstance(space, gym.spaces.Discrete) else space.shape

    def one(obs: np.ndarray) -> np.ndarray:
        try:
            out = np.asarray(fn(obs), dtype=np.float64)
        except Exception as exc:  # the user's function may fail in any way
            raise ExpertError(
                f"expert {spec!r} failed on an observation: {type(exc).__name__}: {exc}"
            ) from None
        if isinstance(space, gym.spaces.Discrete):
            if (
                out.shape not in ((), (1,))
                or not float(out.reshape(-1)[0]).is_integer()
                or not 0 <= out.reshape(-1)[0] < space.n
            ):
                raise ExpertError(
                    f"expert {spec!r} returned {out.tolist()!r}; expected an "
                    f"action index in 0..{space.n - 1}"
                )
            return out.reshape(())
        if out.shape != shape and not (out.size == 1 and shape == (1,)):
            raise ExpertError(
                f"expert {spec!r} returned shape {out.shape}; the "
                f"environment's actions have shape {shape}"
            )
        if not np.all(np.isfinite(out)):
            raise ExpertError(f"expert {spec!r} returned a non-finite action {out.tolist()}")
        return out.reshape(shape)

    def act(X: np.ndarray) -> np.ndarray:
        rows = np.asarray(X, dtype=np.float64)
        return np.stack([one(row) for row in rows]) if len(rows) else np.zeros((0, *shape))

    obs, _ = env.reset(seed=0)
    act(np.asarray(obs, dtype=np.float64).reshape(1, -1))  # fail now, not mid-run
    result = Expert(act, f"function {spec}", discrete)
    if discrete:
        result.act = lambda X: act(X).astype(np.int64)
    return result


def load_expert(spec: str, env: gym.Env) -> Expert:
    """The expert named by ``spec`` (an SB3 model file, or ``module:function``), checked
    against ``env``'s spaces; ExpertError on anything that does not fit."""
    if Path(spec).is_file() or spec.endswith(".zip") or ":" not in spec:
        return _sb3_expert(spec, env)
    return _function_expert(spec, env)
