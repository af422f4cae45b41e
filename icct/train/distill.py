"""Distilling an expert policy into an ICCT (continuous actions) or IDCT (discrete) by DAgger.

DAgger (Ross et al. 2011): the expert drives the first ``samples`` environment steps; then,
for each of ``iterations`` rounds, the current tree drives and the expert labels every state
the tree visits, and the tree is refit on everything gathered so far. For a discrete expert
with a Q-function (DQN) each state is weighted as in VIPER (Bastani et al. 2018) by
``max_a Q(s, a) - min_a Q(s, a)``: the states where a wrong action costs most count most.

Fitting one dataset:

1. the routing starts from CART (scikit-learn, depth log2(leaves), sample weights) on the
   expert's deployed actions (regression) or action indices (classification): each CART
   split ``x_k <= t`` becomes an ICCT node ``-x_k + t >= 0``; a CART leaf above the last
   level gets the median split of its widest feature;
2. every leaf is refit exactly for the states it receives: a continuous leaf's e features and
   its coefficients by weighted least squares of the pre-tanh target ``atanh`` of the
   expert's action scaled to (-1, 1) over every e-subset of the inputs (the best subset),
   then Gauss-Newton on the deployed output's squared error; a discrete leaf's probabilities
   are the weighted action frequencies there;
3. ``epochs`` of Adam on all parameters through the crisp straight-through forward: the
   squared error of the deployed output (``tanh_affine``, scaled by the action range) or
   the cross-entropy of the expert's action; then step 2 again. The fit with the smaller
   weighted loss on the dataset is kept.

After each round the tree is exported and run on ``validation`` episodes (seeds that neither
training nor the final evaluation uses); the best round's tree is the result. With
``restarts`` > 1 each round fits that many trees (different seeds of the routing and the
gradient epochs) and keeps the one with the best validation return: a 4-leaf pendulum tree
is a knife edge, and one fit in several drops the pole where another of the same data
balances it. The result is wrapped in an SB3 agent (SAC with an ICCT actor, or PPO with an
IDCT) so the run directory is a training run's, and ``--finetune`` can continue with SAC:
the critic first learns with the tree fixed (half the steps), then both; the fine-tuned
tree is kept only if its validation return is at least the distilled one's.
"""

from __future__ import annotations

import itertools
import math
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, TextIO

import gymnasium as gym
import numpy as np
import torch
from scipy.optimize import least_squares
from stable_baselines3 import SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback

from ..ir import Policy, evaluate
from ..models import ICCT, IDCT
from ..progress import Progress
from ..recipe import DistillConfig, TrainConfig
from .environments import make_env
from .errors import TrainError
from .experts import Expert, load_expert
from .ppo import make_ppo
from .rollout import rollout, run_episodes
from .runs import (
    EVAL_SEED,
    VALIDATION_SEED,
    final_returns,
    make_agent,
    run_metadata,
    write_run,
)
from .sac import ICCTSACPolicy
from .to_ir import export_agent, tree_of

COLLECT_SEED = 100_000  # DAgger's own episodes start here (plus 10_000 per run seed)
MAX_SUBSETS = 2_000  # exhaustive best-subset search up to this many e-subsets per leaf
_EDGE = 1e-6  # expert actions at the box edge are targets 1e-6 inside it (finite atanh)


@dataclass
class Dataset:
    """Aggregated DAgger data: raw observations, expert actions, weights."""

    X: np.ndarray
    A: np.ndarray
    W: np.ndarray

    def add(self, X: np.ndarray, A: np.ndarray, W: np.ndarray) -> None:
        self.X = np.concatenate([self.X, X])
        self.A = np.concatenate([self.A, A])
        self.W = np.concatenate([self.W, W])


class Task:
    """The environment's action space and how a tree's deployed output is scored."""

    def __init__(self, env: gym.Env) -> None:
        space = env.action_space
        self.discrete = isinstance(space, gym.spaces.Discrete)
        self.n_inputs = int(np.prod(env.observation_space.shape or (1,)))
        if isinstance(space, gym.spaces.Discrete):
            self.n_actions = int(space.n)
        else:
            assert isinstance(space, gym.spaces.Box)
            self.low = space.low.astype(np.float64).reshape(-1)
            self.high = space.high.astype(np.float64).reshape(-1)
            self.n_outputs = self.low.size

    def pre_tanh(self, A: np.ndarray) -> np.ndarray:
        """atanh of the expert's actions scaled to (-1, 1), edges moved 1e-6 inside."""
        z = 2.0 * (A - self.low) / (self.high - self.low) - 1.0
        return np.arctanh(np.clip(z, -1.0 + _EDGE, 1.0 - _EDGE))

    def deployed(self, u: torch.Tensor) -> torch.Tensor:
        low, high = (torch.as_tensor(v, dtype=u.dtype) for v in (self.low, self.high))
        return low + 0.5 * (torch.tanh(u) + 1.0) * (high - low)

    def loss(
        self, tree: ICCT | IDCT, x: torch.Tensor, a: torch.Tensor, w: torch.Tensor
    ) -> torch.Tensor:
        """Weighted mean squared error of the deployed output in units of the action range,
        or weighted cross-entropy of the expert's action."""
        if self.discrete:
            assert isinstance(tree, IDCT)
            nll = -tree.logits(x).gather(1, a.long()[:, None])[:, 0]
            return (w * nll).sum() / w.sum()
        span = torch.as_tensor(self.high - self.low, dtype=x.dtype)
        err = ((self.deployed(tree(x)) - a) / span) ** 2
        return (w * err.sum(dim=1)).sum() / w.sum()


def _new_tree(task: Task, config: DistillConfig) -> ICCT | IDCT:
    if task.discrete:
        return IDCT(task.n_inputs, task.n_actions, config.leaves, dtype=torch.float64)
    return ICCT(task.n_inputs, task.n_outputs, config.leaves, config.features, dtype=torch.float64)


def cart_routing(tree: ICCT | IDCT, task: Task, data: Dataset, seed: int) -> None:
    """Nodes of ``tree`` set from a CART tree of its depth fit on ``data`` (module
    docstring, step 1)."""
    if tree.depth == 0:
        return
    from sklearn.tree import DecisionTreeClassifier, DecisionTreeRegressor

    cls = DecisionTreeClassifier if task.discrete else DecisionTreeRegressor
    cart = cls(max_depth=tree.depth, random_state=seed).fit(data.X, data.A, sample_weight=data.W)
    t = cart.tree_
    weight = torch.zeros_like(tree.node_weight)
    comparator = torch.zeros_like(tree.comparator)
    regions: list[tuple[int, np.ndarray]] = [(0, np.ones(len(data.X), dtype=bool))]
    nodes: dict[int, int | None] = {0: 0}  # heap position -> CART node (None: below a leaf)
    for pos in range(tree.n_nodes):
        node = nodes.get(pos)
        mask = next(m for p, m in regions if p == pos)
        left: int | None
        right: int | None
        if node is not None and t.children_left[node] != -1:
            k, threshold = int(t.feature[node]), float(t.threshold[node])
            left, right = int(t.children_left[node]), int(t.children_right[node])
        else:  # a CART leaf above the last level: split its widest feature at the median
            rows = data.X[mask]
            k = int(np.argmax(rows.var(axis=0))) if len(rows) > 1 else 0
            threshold = float(np.median(rows[:, k])) if len(rows) else 0.0
            left = right = None
        weight[pos, k], comparator[pos] = -1.0, -threshold  # left iff x_k <= threshold
        go_left = data.X[:, k] <= threshold
        nodes[2 * pos + 1], nodes[2 * pos + 2] = left, right
        regions += [(2 * pos + 1, mask & go_left), (2 * pos + 2, mask & ~go_left)]
    with torch.no_grad():
        tree.node_weight.copy_(weight)
        tree.comparator.copy_(comparator)
        tree.alpha.fill_(1.0)


def _leaf_of(tree: ICCT | IDCT, X: np.ndarray) -> np.ndarray:
    """(B,) leaf number (0..leaves-1) each row reaches in the crisp tree."""
    return tree.leaf_index(torch.as_tensor(X, dtype=torch.float64)).numpy() - tree.n_nodes


def _fit_linear(
    X: np.ndarray,
    a: np.ndarray,
    u: np.ndarray,
    w: np.ndarray,
    low: float,
    high: float,
    features: int | None,
) -> tuple[list[int], np.ndarray]:
    """(features, [bias, coefs]) of one leaf output: best subset by weighted least squares
    on the pre-tanh target, then Gauss-Newton on the deployed squared error."""
    m = X.shape[1]
    sw = np.sqrt(w)
    subsets: list[tuple[int, ...]]
    if features is None:
        subsets = [tuple(range(m))]
    elif math.comb(m, features) <= MAX_SUBSETS:
        subsets = list(itertools.combinations(range(m), features))
    else:  # greedy forward selection
        chosen: list[int] = []
        for _ in range(features):
            best = min(
                (j for j in range(m) if j not in chosen),
                key=lambda j: _lstsq(X[:, [*chosen, j]], u, sw)[1],
            )
            chosen.append(best)
        subsets = [tuple(chosen)]
    fits = [(_lstsq(X[:, list(s)], u, sw), s) for s in subsets]
    (theta, _), subset = min(fits, key=lambda f: f[0][1])
    cols = X[:, list(subset)]

    def residual(p: np.ndarray) -> np.ndarray:
        value = p[0] + cols @ p[1:]
        return sw * (low + 0.5 * (np.tanh(value) + 1.0) * (high - low) - a) / (high - low)

    if len(X) > len(theta):
        polished = least_squares(residual, theta, method="lm", max_nfev=200 * len(theta))
        if np.all(np.isfinite(polished.x)) and np.sum(polished.fun**2) <= np.sum(
            residual(theta) ** 2
        ):
            theta = polished.x
    return list(subset), theta


def _lstsq(cols: np.ndarray, u: np.ndarray, sw: np.ndarray) -> tuple[np.ndarray, float]:
    design = np.column_stack([np.ones(len(cols)), cols]) * sw[:, None]
    theta, *_ = np.linalg.lstsq(design, u * sw, rcond=None)
    return theta, float(np.sum((design @ theta - u * sw) ** 2))


def refit_leaves(tree: ICCT | IDCT, task: Task, data: Dataset) -> None:
    """Each leaf refit exactly on the rows it receives (module docstring, step 2); a leaf
    that receives too few rows keeps its values."""
    leaf = _leaf_of(tree, data.X)
    with torch.no_grad():
        for li in range(tree.leaves):
            rows = leaf == li
            if isinstance(tree, IDCT):
                if not rows.any():
                    continue
                counts = (
                    np.bincount(
                        data.A[rows].astype(np.int64),
                        weights=data.W[rows],
                        minlength=task.n_actions,
                    )
                    + 1e-3
                )
                tree.leaf_logits[li] = torch.as_tensor(np.log(counts / counts.sum()))
                continue
            _refit_icct_leaf(tree, task, data, rows, li)


def _refit_icct_leaf(tree: ICCT, task: Task, data: Dataset, rows: np.ndarray, li: int) -> None:
    e = tree.features
    if rows.sum() <= (e if e is not None else tree.n_inputs) + 1:
        return
    X, A, W = data.X[rows], data.A[rows].reshape(int(rows.sum()), -1), data.W[rows]
    U = task.pre_tanh(A)
    for o in range(tree.n_outputs):
        low, high = float(task.low[o]), float(task.high[o])
        if tree.leaf_kind == "static":
            _, theta = _fit_linear(X[:, :0], A[:, o], U[:, o], W, low, high, None)
            tree.leaf_value[li, o] = float(theta[0])
            continue
        subset, theta = _fit_linear(X, A[:, o], U[:, o], W, low, high, e)
        tree.leaf_weight[li, o].zero_()
        tree.leaf_bias[li, o].zero_()
        for j, coef in zip(subset, theta[1:], strict=True):
            tree.leaf_weight[li, o, j] = float(coef)
        if tree.leaf_kind == "complete":
            tree.leaf_bias[li, o] = float(theta[0])
            continue
        tree.leaf_selector[li, o].zero_()
        for rank, j in enumerate(subset):
            tree.leaf_selector[li, o, j] = float(len(subset) - rank)  # picked in this order
        tree.leaf_bias[li, o, subset[0]] = float(theta[0])


def _dataset_loss(tree: ICCT | IDCT, task: Task, data: Dataset) -> float:
    tree.eval()
    with torch.no_grad():
        return float(task.loss(tree, *_tensors(data)))


def _tensors(data: Dataset) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    return (
        torch.as_tensor(data.X, dtype=torch.float64),
        torch.as_tensor(data.A, dtype=torch.float64).reshape(len(data.X), -1)
        if data.A.ndim > 1
        else torch.as_tensor(data.A, dtype=torch.float64),
        torch.as_tensor(data.W, dtype=torch.float64),
    )


def _gradient_epochs(
    tree: ICCT | IDCT, task: Task, data: Dataset, config: DistillConfig, generator: torch.Generator
) -> None:
    x, a, w = _tensors(data)
    optimizer = torch.optim.Adam(tree.parameters(), lr=config.learning_rate)
    tree.train()
    for _ in range(config.epochs):
        order = torch.randperm(len(x), generator=generator)
        for start in range(0, len(x), config.batch_size):
            rows = order[start : start + config.batch_size]
            loss = task.loss(tree, x[rows], a[rows], w[rows])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    tree.eval()


def fit_tree(
    task: Task, data: Dataset, config: DistillConfig, seed: int
) -> tuple[ICCT | IDCT, str]:
    """A tree fit to ``data`` (module docstring, steps 1-3), float64, and which steps made
    the kept fit."""
    torch.manual_seed(seed)
    tree = _new_tree(task, config)
    cart_routing(tree, task, data, seed)
    refit_leaves(tree, task, data)
    tree.eval()
    first_loss = _dataset_loss(tree, task, data)
    tuned = _new_tree(task, config)
    tuned.load_state_dict(tree.state_dict())
    _gradient_epochs(tuned, task, data, config, torch.Generator().manual_seed(seed))
    refit_leaves(tuned, task, data)
    if _dataset_loss(tuned, task, data) < first_loss:
        return tuned, "cart, refit, gradient, refit"
    return tree, "cart, refit"


def _act_of(expert: Expert) -> Any:
    def act(obs: np.ndarray) -> Any:
        out = expert.act(np.asarray(obs, dtype=np.float64).reshape(1, -1))[0]
        return int(out) if expert.discrete else out

    return act


def collect(env: gym.Env, act: Any, samples: int, first_seed: int) -> tuple[np.ndarray, int]:
    """(states visited, episodes begun) while ``act`` drives ``env`` for ``samples`` steps
    (the last episode is cut short), resetting with seeds from ``first_seed``."""
    states: list[np.ndarray] = []
    episode = 0
    while len(states) < samples:
        obs, _ = env.reset(seed=first_seed + episode)
        episode += 1
        done = False
        while not done and len(states) < samples:
            states.append(np.asarray(obs, dtype=np.float64).reshape(-1))
            obs, _, terminated, truncated, _ = env.step(act(obs))
            done = terminated or truncated
    return np.array(states), episode


def _labels(expert: Expert, task: Task, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    A = np.asarray(expert.act(X))
    A = (
        A.astype(np.float64).reshape(len(X))
        if task.discrete
        else A.astype(np.float64).reshape(len(X), task.n_outputs)
    )
    if expert.q_values is None:
        return A, np.ones(len(X))
    q = np.asarray(expert.q_values(X), dtype=np.float64)
    return A, q.max(axis=1) - q.min(axis=1) + 1e-8


def _tree_agent(tree: ICCT | IDCT, task: Task, config: DistillConfig) -> BaseAlgorithm:
    """An SB3 agent (SAC with an ICCT actor, PPO with an IDCT) holding ``tree``'s values."""
    env = make_env(config.env_id)
    if task.discrete:
        agent: BaseAlgorithm = make_ppo(env, leaves=config.leaves, seed=config.seed)
    else:
        agent = make_agent(
            TrainConfig(
                config.env_id,
                "sac",
                leaves=config.leaves,
                features=config.features,
                seed=config.seed,
                learning_starts=0,
            )
        )
        policy = agent.policy
        assert isinstance(policy, ICCTSACPolicy)  # make_agent's tree SAC
        with torch.no_grad():  # start fine-tuning from a narrow Gaussian around the tree
            policy.actor.leaf_log_std.fill_(-2.0)
    with torch.no_grad():
        for name, value in tree.state_dict().items():
            tree_of(agent).state_dict()[name].copy_(value)
    return agent


class _FreezeActor(BaseCallback):
    """The actor's learning rate is 0 for the first ``steps`` steps (the critic learns)."""

    def __init__(self, steps: int) -> None:
        super().__init__()
        self.steps = steps
        self.scales: list[float] = []

    def _actor_optimizer(self) -> torch.optim.Optimizer:
        assert isinstance(self.model, SAC)  # fine-tuning runs SAC only
        return self.model.actor.optimizer

    def _on_training_start(self) -> None:
        groups = self._actor_optimizer().param_groups
        self.scales = [g["lr_scale"] for g in groups]
        for g in groups:
            g["lr_scale"] = 0.0

    def _on_step(self) -> bool:
        if self.num_timesteps == self.steps:
            for g, scale in zip(self._actor_optimizer().param_groups, self.scales, strict=True):
                g["lr_scale"] = scale
        return True


@dataclass
class Round:
    """One DAgger round: the tree fit on the data so far, its SB3 agent and IR policy."""

    tree: ICCT | IDCT
    agent: BaseAlgorithm
    policy: Policy
    record: dict[str, Any]


def dagger(
    expert: Expert, env: gym.Env, task: Task, config: DistillConfig, stream: TextIO | None = None
) -> tuple[list[Round], Dataset]:
    """Every DAgger round (module docstring) and the aggregated dataset."""
    torch.manual_seed(config.seed)
    bar = Progress("distilling", config.iterations + 1, stream, unit="rounds")
    seeds = COLLECT_SEED + 10_000 * config.seed
    X, episodes = collect(env, _act_of(expert), config.samples, seeds)
    data = Dataset(X, *_labels(expert, task, X))
    rounds: list[Round] = []
    for it in range(config.iterations + 1):
        tried = [_candidate(task, data, config, it, r) for r in range(config.restarts)]
        best = max(tried, key=lambda r: r.record["mean"])  # ties: the first
        best.record["restart_means"] = [r.record["mean"] for r in tried]
        rounds.append(best)
        mean, policy = best.record["mean"], best.policy
        bar.advance(f"validation {mean:.1f}")
        if it < config.iterations:
            X, begun = collect(env, _ir_act(policy, task), config.samples, seeds + episodes)
            episodes += begun
            data.add(X, *_labels(expert, task, X))
    return rounds, data


def _candidate(task: Task, data: Dataset, config: DistillConfig, it: int, restart: int) -> Round:
    """One fit of round ``it`` (seeded by the run's seed, the round and the restart), exported
    and run on the validation episodes."""
    tree, how = fit_tree(task, data, config, config.seed + it + 1000 * restart)
    agent = _tree_agent(tree, task, config)
    policy = export_agent(agent, config.env_id)
    returns = rollout(policy, config.env_id, config.validation_episodes, VALIDATION_SEED)
    record = {
        "step": it,
        "samples": len(data.X),
        "returns": returns,
        "mean": sum(returns) / len(returns),
        "loss": _dataset_loss(tree, task, data),
        "fit": how,
    }
    return Round(tree, agent, policy, record)


def check_distill(config: DistillConfig, run_dir: Path) -> tuple[gym.Env, Task, Expert]:
    """The environment, its task and the expert, or TrainError naming what does not fit
    (before anything is written)."""
    config.check()
    if run_dir.exists() and not run_dir.is_dir():
        raise TrainError(f"run directory {str(run_dir)!r} exists and is not a directory")
    if (run_dir / "model.zip").exists():
        raise TrainError(f"{str(run_dir)!r} already holds a run; choose another -o or remove it")
    env = make_env(config.env_id)
    if (
        not isinstance(env.observation_space, gym.spaces.Box)
        or len(env.observation_space.shape or ()) != 1
    ):
        raise TrainError(
            f"icct distills on flat Box observations, {config.env_id} has {env.observation_space}"
        )
    if not isinstance(env.action_space, gym.spaces.Box | gym.spaces.Discrete):
        raise TrainError(f"icct distills into Box or Discrete actions, not {env.action_space}")
    task = Task(env)
    if task.discrete and config.finetune:
        raise TrainError("--finetune runs SAC, which needs continuous (Box) actions")
    if config.features is not None and not task.discrete and config.features > task.n_inputs:
        raise TrainError(
            f"features ({config.features}) exceeds the {task.n_inputs} "
            f"observation features of {config.env_id}"
        )
    return env, task, load_expert(config.expert, env)


def distill_run(
    config: DistillConfig,
    run_dir: str | Path,
    stream: TextIO | None = sys.stderr,
    threads: int | None = 1,
) -> dict[str, Any]:
    """Distill ``config.expert`` into a tree and write the run directory; returns the
    contents of evaluations.json. The expert and the settings are checked first.
    ``threads``: torch's intra-op threads, as for ``train_run`` (one is fastest here)."""
    run_dir = Path(run_dir)
    env, task, expert = check_distill(config, run_dir)
    if threads is not None:
        torch.set_num_threads(threads)
    config = DistillConfig(**{**asdict(config), "algo": "ppo" if task.discrete else "sac"})
    start = time.perf_counter()
    rounds, data = dagger(expert, env, task, config, stream)
    seconds = time.perf_counter() - start
    best = max(reversed(rounds), key=lambda r: r.record["mean"])  # ties: the latest
    summary: dict[str, Any] = {
        "config": asdict(config),
        "expert": expert.describe,
        "distill_seconds": seconds,
        "labelled_states": len(data.X),
        "evaluations": [r.record for r in rounds],
        "best_round": best.record["step"],
        "x_label": "DAgger round",
        "curve_label": f"IR policy ({config.validation_episodes} validation episodes)",
        "viper_weights": expert.q_values is not None,
    }
    agent = best.agent
    if config.finetune:
        agent, summary["finetune"] = _finetune(agent, config, best.record["mean"], stream)
    policy = export_agent(agent, config.env_id, metadata=run_metadata(config))
    final = final_returns(agent, policy, config.env_id, config.eval_episodes)
    final["expert"] = run_episodes(config.env_id, _act_of(expert), config.eval_episodes, EVAL_SEED)
    final["kept"] = _kept(final["ir"], final["expert"])
    summary["final"] = final
    write_run(run_dir, agent, policy, {"config.json": asdict(config), "evaluations.json": summary})
    return summary


def _ir_act(policy: Policy, task: Task) -> Any:
    def act(obs: np.ndarray) -> Any:
        out = evaluate(policy, np.asarray(obs, dtype=np.float64).reshape(-1))
        return out if task.discrete else np.asarray(out, dtype=np.float32)

    return act


def _kept(ir: list[float], expert: list[float]) -> float | None:
    """Mean IR return over mean expert return (None when the expert's mean is not
    positive, where a ratio says nothing)."""
    e = sum(expert) / len(expert)
    return (sum(ir) / len(ir)) / e if e > 0 else None


def _finetune(
    agent: BaseAlgorithm, config: DistillConfig, before: float, stream: TextIO | None
) -> tuple[BaseAlgorithm, dict[str, Any]]:
    """SAC fine-tuning (module docstring); the distilled agent back when it did not help."""
    saved = {k: v.clone() for k, v in agent.policy.state_dict().items()}
    start = time.perf_counter()
    bar = Progress("fine-tuning", config.finetune, stream, unit="steps")

    class _Bar(BaseCallback):
        def _on_step(self) -> bool:
            bar.update(self.num_timesteps)
            return True

    agent.learn(config.finetune, callback=[_FreezeActor(config.finetune // 2), _Bar()])
    after_policy = export_agent(agent, config.env_id)
    returns = rollout(after_policy, config.env_id, config.validation_episodes, VALIDATION_SEED)
    after = sum(returns) / len(returns)
    kept = after >= before
    if not kept:
        agent.policy.load_state_dict(saved)
    return agent, {
        "steps": config.finetune,
        "seconds": time.perf_counter() - start,
        "validation_before": before,
        "validation_after": after,
        "kept_finetuned": kept,
    }
