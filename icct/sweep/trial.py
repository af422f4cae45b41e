"""One sweep trial: an ordinary run directory (``icct train``'s, ``icct distill``'s or
``icct pnt train``'s) under ``DIR/runs/NAME`` and its row of results.csv in
``DIR/trials/NAME.json``.

``run_trial`` is what a Ray worker runs; it never raises for a failing trial (a bad
environment, a setting only the learner refuses, a crash of the learner): the record says
``status = "error"`` with the one-line reason, so one failure never stops a sweep. The
record is written atomically after the run directory is complete: a trial with a record
of status "ok" is finished (``--resume`` skips it).
"""

from __future__ import annotations

import json
import os
import statistics
import time
from pathlib import Path
from typing import Any

from ..files import write_text_atomic
from .spec import Trial

RUNS = "runs"
TRIALS = "trials"


def run_dir(out: str | Path, trial: Trial) -> Path:
    return Path(out) / RUNS / trial.name


def record_path(out: str | Path, trial: Trial) -> Path:
    return Path(out) / TRIALS / f"{trial.name}.json"


def read_record(out: str | Path, trial: Trial) -> dict[str, Any] | None:
    """The trial's record, or None when it has none (never run, or killed while running)."""
    try:
        return json.loads(record_path(out, trial).read_text())
    except (OSError, ValueError):
        return None


def write_record(out: str | Path, trial: Trial, record: dict[str, Any]) -> None:
    path = record_path(out, trial)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, json.dumps(record, indent=2, allow_nan=False) + "\n")


def base_record(trial: Trial, out: str | Path) -> dict[str, Any]:
    """The columns that come from the trial's settings (results are filled in later)."""
    s = trial.settings
    if trial.kind == "pnt":
        env, algo = f"pnt/{s['dataset']}", "pnt"
    else:
        env = s["env_id"]
        algo = "distill" if trial.kind == "distill" else s.get("algo", "sac")
    tree = not (trial.kind == "train" and s.get("actor") == "mlp") and trial.kind != "pnt"
    features = s.get("features", 2) if tree and algo != "ppo" else ""
    return {
        "name": trial.name,
        "group": trial.group,
        "label": trial.label,
        "kind": trial.kind,
        "env": env,
        "algo": algo,
        "leaves": s.get("leaves", 4) if tree else "",
        "features": "all" if features is None else features,
        "seed": s["seed"],
        "steps": "",
        "return_ir": "",
        "return_torch": "",
        "active_parameters": "",
        "seconds": "",
        "run_dir": str(run_dir(out, trial)),
        "status": "",
        "error": "",
    }


def run_trial(trial: Trial, out: str | Path) -> dict[str, Any]:
    """Run ``trial`` into ``run_dir(out, trial)`` and write its record; returns the record."""
    record = base_record(trial, out)
    start = time.perf_counter()
    try:
        record.update(_run(trial, run_dir(out, trial)))
        record["status"] = "ok"
    except Exception as exc:  # any failure of one trial is its result, not the sweep's end
        record["status"] = "error"
        record["error"] = " ".join(f"{type(exc).__name__}: {exc}".split())[:500]
    record["seconds"] = time.perf_counter() - start
    write_record(out, trial, record)
    return record


def _run(trial: Trial, target: Path) -> dict[str, Any]:
    import torch

    torch.set_num_threads(1)
    if trial.kind == "pnt":
        return _pnt(trial, target)
    from ..ir import load, stats
    from ..recipe import DistillConfig, TrainConfig

    if trial.kind == "distill":
        from ..train.distill import distill_run

        summary = distill_run(DistillConfig(**trial.settings), target, stream=None, threads=1)
        steps = summary["labelled_states"] + summary.get("finetune", {}).get("steps", 0)
    else:
        from ..train import train_run

        summary = train_run(TrainConfig(**trial.settings), target, stream=None, threads=1)
        steps = summary["steps_trained"]
    final = summary["final"]
    if "ir" in final:
        return {
            "steps": steps,
            "return_ir": _mean(final["ir"]),
            "return_torch": _mean(final["torch"]),
            "active_parameters": stats(load(target / "policy.json")).active_parameters,
        }
    return {
        "steps": steps,
        "return_torch": _mean(final["torch_float32"]),
        "active_parameters": mlp_actor_parameters(target),
    }


def _pnt(trial: Trial, target: Path) -> dict[str, Any]:
    """A PNT run: "returns" are held-out accuracies (the IR policy's, the PNT's own)."""
    from ..ir import load, stats
    from ..pnt.runs import train_run

    s = trial.settings
    metrics = train_run(
        s["dataset"],
        s["seed"],
        target,
        quick=s.get("quick", False),
        epochs=s.get("epochs"),
        baselines=s.get("baselines", False),
        restarts=s.get("restarts"),
    )
    return {
        "leaves": 2 ** metrics["config"]["depth"],
        "steps": metrics["config"]["epochs"],
        "return_ir": metrics["accuracy_ir"],
        "return_torch": metrics["accuracy"],
        "active_parameters": stats(load(target / "policy.json")).active_parameters,
    }


def mlp_actor_parameters(target: Path) -> int:
    """Weights and biases of an MLP actor's mean action (SAC: ``latent_pi`` and ``mu``;
    PPO: the policy branch and ``action_net``), as Table 7.1 counts its MLPs (MLP-Max on
    Inverted Pendulum: 67329 = 4*256+256 + 256*256+256 + 256+1); the log-std head, which
    the deterministic policy does not use, is not counted."""
    from ..train import load_agent

    agent, _ = load_agent(target)
    policy: Any = agent.policy
    if hasattr(policy, "actor"):
        parts = [policy.actor.latent_pi, policy.actor.mu]
    else:
        parts = [policy.mlp_extractor.policy_net, policy.action_net]
    return sum(int(p.numel()) for part in parts for p in part.parameters())


def _mean(values: list[float]) -> float:
    return statistics.fmean(values)


def tune_entry(config: dict[str, Any]) -> dict[str, Any]:
    """The Ray Tune function trainable: run the trial named by ``config`` from the
    driver's working directory (relative expert paths and ``module:function`` experts
    resolve as they do for ``icct distill``); reports the numeric columns to Tune."""
    os.chdir(config["cwd"])
    record = run_trial(Trial.from_dict(config["trial"]), config["out"])
    return {
        "status_ok": record["status"] == "ok",
        **{
            k: record[k]
            for k in ("return_ir", "return_torch", "seconds")
            if isinstance(record[k], float)
        },
    }
