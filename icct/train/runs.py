"""Training runs on disk: train an agent, save it with its IR policy, evaluations and
learning curve, and load or export a run later.

A run directory holds ``config.json``, ``model.zip`` (the SB3 checkpoint), ``policy.json``
(the IR), ``evaluations.json`` (returns during training, and the final returns of the torch
model and of the IR policy on the same episode seeds) and ``learning_curve.png``.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, TextIO

import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm

from ..ir import Policy, dumps
from ..ir.jsonio import write_text_atomic
from ..models import check_leaves
from .callbacks import EvaluationCallback
from .environments import make_env
from .errors import TrainError
from .export import export_agent
from .ppo import make_ppo
from .rollout import rollout, run_episodes
from .sac import make_sac

ALGOS = ("sac", "ppo")
EVAL_SEED = 10_000  # evaluation episodes never reuse training seeds


@dataclass(frozen=True)
class TrainConfig:
    """What a run was trained with (written to ``config.json``)."""

    env_id: str
    algo: str = "sac"
    leaves: int = 4
    features: int | None = 2
    steps: int = 20_000
    seed: int = 0
    eval_every: int = 5_000
    eval_episodes: int = 5
    learning_starts: int = 1_000
    batch_size: int = 256
    learning_rate: float = 5e-4
    gumbel: bool = False
    l1: float = 0.0

    def check(self) -> None:
        """TrainError naming the first bad setting."""
        if self.algo not in ALGOS:
            raise TrainError(f"algo must be one of {', '.join(ALGOS)}, got {self.algo!r}")
        try:
            check_leaves(self.leaves)
        except ValueError as exc:
            raise TrainError(str(exc)) from None
        for name in ("steps", "eval_every", "eval_episodes", "batch_size"):
            if getattr(self, name) < 1:
                raise TrainError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.features is not None and self.features < 0:
            raise TrainError(f"features must be >= 0, got {self.features}")


def make_agent(config: TrainConfig) -> BaseAlgorithm:
    """A fresh SB3 agent for ``config`` on a new environment."""
    config.check()
    env = make_env(config.env_id)
    n_inputs = int(env.observation_space.shape[0]) if env.observation_space.shape else 0
    if config.features is not None and config.features > n_inputs:
        raise TrainError(f"features ({config.features}) exceeds the {n_inputs} observation "
                         f"features of {config.env_id}")
    tree = {"gumbel": config.gumbel}
    try:
        if config.algo == "ppo":
            n_steps = min(2048, config.steps)
            return make_ppo(env, leaves=config.leaves, seed=config.seed, tree_kwargs=tree,
                            learning_rate=config.learning_rate, n_steps=n_steps,
                            batch_size=min(config.batch_size, n_steps))
        return make_sac(env, leaves=config.leaves, features=config.features, seed=config.seed,
                        tree_kwargs={**tree, "l1": config.l1},
                        learning_starts=config.learning_starts, batch_size=config.batch_size,
                        learning_rate=config.learning_rate)
    except ValueError as exc:
        raise TrainError(str(exc)) from None


def _check_new_run_dir(run_dir: Path) -> None:
    if run_dir.exists() and not run_dir.is_dir():
        raise TrainError(f"run directory {str(run_dir)!r} exists and is not a directory")
    if (run_dir / "model.zip").exists():
        raise TrainError(f"{str(run_dir)!r} already holds a run; choose another -o or "
                         f"remove it")


def train_run(config: TrainConfig, run_dir: str | Path, stream: TextIO | None = sys.stderr,
              threads: int | None = 1) -> dict[str, Any]:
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
    callback = EvaluationCallback(config.env_id, min(config.eval_every, config.steps),
                                  config.eval_episodes, EVAL_SEED, config.steps, stream)
    start = time.perf_counter()
    agent.learn(total_timesteps=config.steps, callback=callback)
    seconds = time.perf_counter() - start
    run_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(run_dir / "config.json", json.dumps(asdict(config), indent=2) + "\n")
    agent.save(run_dir / "model.zip")
    policy = export_agent(agent, config.env_id, metadata=_run_metadata(config))
    write_text_atomic(run_dir / "policy.json", dumps(policy))
    final = callback.evaluations[-1]
    summary = {
        "config": asdict(config),
        "train_seconds": seconds,
        "env_steps_per_second": config.steps / seconds,
        "evaluations": callback.evaluations,
        "final": {"torch": final["returns"],
                  "ir": rollout(policy, config.env_id, config.eval_episodes, EVAL_SEED)},
    }
    write_text_atomic(run_dir / "evaluations.json", json.dumps(summary, indent=2) + "\n")
    plot_learning_curve(summary, run_dir / "learning_curve.png")
    return summary


def _run_metadata(config: TrainConfig) -> dict[str, Any]:
    return {"train": {k: v for k, v in asdict(config).items() if k != "env_id"}}


def plot_learning_curve(summary: dict[str, Any], out: Path) -> None:
    """Mean evaluation return (and the min-max band) against training steps, as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    evals = summary["evaluations"]
    steps = [e["step"] for e in evals]
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    ax.plot(steps, [e["mean"] for e in evals], marker="o", label="torch model (deterministic)")
    ax.fill_between(steps, [min(e["returns"]) for e in evals],
                    [max(e["returns"]) for e in evals], alpha=0.25)
    ir = summary["final"]["ir"]
    ax.scatter([steps[-1]], [sum(ir) / len(ir)], marker="x", color="black", zorder=3,
               label="IR policy (final)")
    config = summary["config"]
    ax.set(xlabel="environment steps", ylabel="evaluation return",
           title=f"{config['env_id']}: {config['algo']} with a {config['leaves']}-leaf tree")
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def load_config(run_dir: str | Path) -> TrainConfig:
    """The TrainConfig of a run; TrainError when ``run_dir`` is not a run directory."""
    path = Path(run_dir) / "config.json"
    if not (Path(run_dir) / "model.zip").is_file() or not path.is_file():
        raise TrainError(f"{str(run_dir)!r} is not a run directory (expected config.json "
                         f"and model.zip from 'icct train')")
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
    return export_agent(agent, config.env_id, metadata=_run_metadata(config))


def torch_returns(agent: BaseAlgorithm, env_id: str, episodes: int,
                  seed: int = EVAL_SEED) -> list[float]:
    """Deterministic episode returns of the torch agent on the given episode seeds."""
    return run_episodes(env_id, lambda obs: agent.predict(obs, deterministic=True)[0],
                        episodes, seed)
