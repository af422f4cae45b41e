"""Training runs on disk: train an agent, save it with its IR policy, evaluations and
learning curve, and load or export a run later.

A run directory holds ``config.json``, ``model.zip`` (the SB3 checkpoint), ``policy.json``
(the IR; not for an MLP actor), ``evaluations.json`` (returns during training, and the final
returns of a float64 copy of the torch tree and of the IR policy on the same episode seeds,
with the float32 model's beside them: ``final_returns``) and ``learning_curve.png``.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
import time
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any, TextIO

import gymnasium as gym
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback

from ..files import write_text_atomic
from ..ir import Policy, dumps
from ..recipe import TrainConfig
from .callbacks import EvaluationCallback, MedianSplits
from .double import float64_returns
from .environments import make_env
from .errors import TrainError
from .ppo import make_ppo
from .rollout import rollout, run_episodes
from .sac import SAC_DEFAULTS, make_sac
from .to_ir import export_agent

EVAL_SEED = 10_000  # evaluation episodes never reuse training seeds
VALIDATION_SEED = 20_000  # the episodes that choose (a checkpoint, a DAgger round)


def make_agent(config: TrainConfig) -> BaseAlgorithm:
    """A fresh SB3 agent for ``config`` on a new environment."""
    config.check()
    env = make_env(config.env_id)
    n_inputs = int(env.observation_space.shape[0]) if env.observation_space.shape else 0
    if config.features is not None and config.features > n_inputs:
        raise TrainError(
            f"features ({config.features}) exceeds the {n_inputs} observation "
            f"features of {config.env_id}"
        )
    tree = {"gumbel": config.gumbel}
    try:
        if config.algo == "ppo":
            n_steps = min(2048, config.steps)
            ppo: dict[str, Any] = {
                "learning_rate": config.learning_rate,
                "n_steps": n_steps,
                "batch_size": min(config.batch_size, n_steps),
            }
            if config.actor == "mlp":
                return PPO("MlpPolicy", env, seed=config.seed, device="cpu", verbose=0, **ppo)
            return make_ppo(env, leaves=config.leaves, seed=config.seed, tree_kwargs=tree, **ppo)
        if not isinstance(env.action_space, gym.spaces.Box):
            raise TrainError(f"SAC needs a continuous (Box) action space, got {env.action_space}")
        sac = {
            "learning_starts": config.learning_starts,
            "batch_size": config.batch_size,
            "learning_rate": config.learning_rate,
            "gradient_steps": config.gradient_steps,
            "ent_coef": f"auto_{config.ent_coef_init}",
            "target_entropy": "auto" if config.target_entropy is None else config.target_entropy,
        }
        if config.actor == "mlp":
            return SAC(
                "MlpPolicy",
                env,
                seed=config.seed,
                device="cpu",
                verbose=0,
                policy_kwargs={"net_arch": {"pi": [256, 256], "qf": list(config.critic)}},
                **{**SAC_DEFAULTS, **sac},
            )
        lr = config.learning_rate
        scales = {"nodes": (config.node_lr or lr) / lr, "leaves": (config.leaf_lr or lr) / lr}
        return make_sac(
            env,
            leaves=config.leaves,
            features=config.features,
            seed=config.seed,
            tree_kwargs={
                **tree,
                "l1": config.l1,
                "alpha": config.alpha_init,
                "tau": config.argmax_tau,
                "credit": config.credit,
            },
            log_std=config.log_std,
            lr_scales=scales,
            critic=config.critic,
            **sac,
        )
    except ValueError as exc:
        raise TrainError(str(exc)) from None


def _check_new_run_dir(run_dir: Path) -> None:
    if run_dir.exists() and not run_dir.is_dir():
        raise TrainError(f"run directory {str(run_dir)!r} exists and is not a directory")
    if (run_dir / "model.zip").exists():
        raise TrainError(f"{str(run_dir)!r} already holds a run; choose another -o or remove it")


def train_run(
    config: TrainConfig,
    run_dir: str | Path,
    stream: TextIO | None = sys.stderr,
    threads: int | None = 1,
) -> dict[str, Any]:
    """Train, then write the run directory; returns the contents of evaluations.json.

    ``threads``: torch's intra-op threads for the run (None: leave as is). One is fastest
    for these small networks: on shared cores extra threads spin and slow every step down
    (a 4-leaf ICCT update took 116 ms with 2 busy threads, 2.3 ms with one).
    """
    run_dir = Path(run_dir)
    _check_new_run_dir(run_dir)
    if threads is not None:
        torch.set_num_threads(threads)
    agent = make_agent(config)
    callback = EvaluationCallback(
        config.env_id,
        min(config.eval_every, config.steps),
        config.validation_episodes,
        VALIDATION_SEED,
        config.steps,
        stream,
        keep_best=config.keep_best,
        stop_return=config.stop_return,
    )
    callbacks: list[BaseCallback] = [callback]
    if config.split_init == "median" and config.algo == "sac" and config.actor == "tree":
        callbacks.insert(0, MedianSplits(config.learning_starts))
    start = time.perf_counter()
    agent.learn(total_timesteps=config.steps, callback=callbacks)
    seconds = time.perf_counter() - start
    kept = callback.restore_best() if config.keep_best else None
    summary: dict[str, Any] = {
        "config": asdict(config),
        "train_seconds": seconds,
        "steps_trained": int(agent.num_timesteps),
        "env_steps_per_second": agent.num_timesteps / seconds,
        "evaluations": callback.evaluations,
        "curve_label": f"validation episodes (seeds {VALIDATION_SEED}+), float32 model",
        "kept_step": kept if kept is not None else int(agent.num_timesteps),
        "final": {"torch_float32": torch_returns(agent, config.env_id, config.eval_episodes)},
    }
    policy = None
    if config.actor == "tree":
        policy = export_agent(agent, config.env_id, metadata=run_metadata(config))
        summary["final"] = final_returns(
            agent, policy, config.env_id, config.eval_episodes, summary["final"]["torch_float32"]
        )
    write_run(run_dir, agent, policy, {"config.json": asdict(config), "evaluations.json": summary})
    return summary


def final_returns(
    agent: BaseAlgorithm,
    policy: Policy,
    env_id: str,
    episodes: int,
    float32: list[float] | None = None,
) -> dict[str, Any]:
    """The final comparison on the evaluation seeds: the float64 copy of the torch tree
    (``torch``), the IR policy through the reference evaluator (``ir``), how many
    observations the float64 copy acted on were within 1e-9 of a threshold
    (``near_threshold_steps``: only there can the two differ), and, when given, the returns
    of the float32 model that was trained (``torch_float32``)."""
    double, near = float64_returns(agent, policy, env_id, episodes, EVAL_SEED)
    final = {
        "torch": double,
        "ir": rollout(policy, env_id, episodes, EVAL_SEED),
        "near_threshold_steps": near,
        "torch_dtype": "float64",
    }
    if float32 is not None:
        final["torch_float32"] = float32
    return final


def write_run(
    run_dir: Path, agent: BaseAlgorithm, policy: Policy | None, files: dict[str, Any]
) -> None:
    """``model.zip``, ``policy.json`` (when there is a tree) and the JSON ``files`` written
    into a staging directory and then moved into ``run_dir``, and the learning curve of
    ``files["evaluations.json"]``: an interrupted run leaves no half-written file."""
    run_dir.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=run_dir, prefix=".staging-"))
    try:
        agent.save(staging / "model.zip")
        if policy is not None:
            write_text_atomic(staging / "policy.json", dumps(policy))
        for name, value in files.items():
            write_text_atomic(staging / name, json.dumps(value, indent=2) + "\n")
        plot_learning_curve(files["evaluations.json"], staging / "learning_curve.png")
        for path in sorted(staging.iterdir()):
            os.replace(path, run_dir / path.name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def run_metadata(config: Any) -> dict[str, Any]:
    """The policy's metadata for a run's config (TrainConfig, or DistillConfig: "distill")."""
    key = "distill" if hasattr(config, "expert") else "train"
    return {key: {k: v for k, v in asdict(config).items() if k != "env_id"}}


def plot_learning_curve(summary: dict[str, Any], out: Path) -> None:
    """Mean evaluation return (and the min-max band) against training steps, as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    evals = summary["evaluations"]
    steps = [e["step"] for e in evals]
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    ax.plot(
        steps,
        [e["mean"] for e in evals],
        marker="o",
        label=summary.get("curve_label", "float32 model (deterministic)"),
    )
    ax.fill_between(
        steps, [min(e["returns"]) for e in evals], [max(e["returns"]) for e in evals], alpha=0.25
    )
    final = summary["final"]
    at = summary.get("kept_step", steps[-1] if steps else 0)
    kept = " (kept checkpoint)" if steps and at != steps[-1] else ""
    for key, label, marker in (
        ("ir", f"IR policy, evaluation episodes{kept}", "x"),
        ("expert", "expert, evaluation episodes", "+"),
    ):
        if final.get(key) and steps:
            ax.scatter(
                [at],
                [sum(final[key]) / len(final[key])],
                marker=marker,
                color="black",
                zorder=3,
                label=label,
            )
    config = summary["config"]
    what = f"a {config['leaves']}-leaf tree" if config.get("actor", "tree") == "tree" else "an MLP"
    ax.set(
        xlabel=summary.get("x_label", "environment steps"),
        ylabel="evaluation return",
        title=f"{config['env_id']}: {config.get('algo', 'distill')} with {what}",
    )
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def load_config(run_dir: str | Path) -> TrainConfig:
    """The TrainConfig of a run; TrainError when ``run_dir`` is not a run directory."""
    path = Path(run_dir) / "config.json"
    if not (Path(run_dir) / "model.zip").is_file() or not path.is_file():
        raise TrainError(
            f"{str(run_dir)!r} is not a run directory (expected config.json "
            f"and model.zip from 'icct train')"
        )
    try:
        data = json.loads(path.read_text())
        known = {f.name for f in fields(TrainConfig)}
        return TrainConfig(**{k: v for k, v in data.items() if k in known})
    except (ValueError, TypeError) as exc:
        raise TrainError(f"{str(path)!r} is not a valid run config: {exc}") from None


def load_agent(run_dir: str | Path) -> tuple[BaseAlgorithm, TrainConfig]:
    """The SB3 agent saved in a run, and its config."""
    config = load_config(run_dir)
    cls = PPO if config.algo == "ppo" else SAC
    return cls.load(Path(run_dir) / "model.zip", device="cpu"), config


def export_run(run_dir: str | Path) -> Policy:
    """The IR policy of a saved run, rebuilt from its checkpoint."""
    agent, config = load_agent(run_dir)
    raw = json.loads((Path(run_dir) / "config.json").read_text())
    if "expert" in raw:  # a distillation run
        from ..recipe import DistillConfig

        known = {f.name for f in fields(DistillConfig)}
        return export_agent(
            agent,
            config.env_id,
            metadata=run_metadata(DistillConfig(**{k: v for k, v in raw.items() if k in known})),
        )
    return export_agent(agent, config.env_id, metadata=run_metadata(config))


def torch_returns(
    agent: BaseAlgorithm, env_id: str, episodes: int, seed: int = EVAL_SEED
) -> list[float]:
    """Deterministic episode returns of the torch agent on the given episode seeds."""
    return run_episodes(
        env_id, lambda obs: agent.predict(obs, deterministic=True)[0], episodes, seed
    )
