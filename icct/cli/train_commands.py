"""The commands that learn and run tree policies: train, export, rollout.

torch and stable-baselines3 are imported inside the handlers, so every other command (and
``icct --help``) starts without them.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from functools import partial
from typing import Any

from ..ir import load
from .common import (
    AddCommand,
    UsageError,
    add_plain,
    int_at_least,
    number_at_least,
    print_json,
    write_bytes,
    write_policy,
    write_text,
)

POSITIVE = number_at_least(0, strict=True)
REAL = number_at_least(-math.inf)


@contextmanager
def _usage_errors() -> Iterator[None]:
    """Training errors (bad env id, run dir, settings) reported as usage errors."""
    from ..train import TrainError

    try:
        yield
    except (TrainError, ValueError) as exc:
        raise UsageError(str(exc)) from None


def _features(text: str) -> int | None:
    if text == "all":
        return None
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(
            f"expected a number of features >= 0 or 'all', got {text!r}"
        )
    return value


def _train(args: argparse.Namespace) -> int:
    from ..train import TrainConfig, train_run

    if args.l1 and args.features is not None:
        raise UsageError("--l1 needs complete leaves: add --features all")
    config = TrainConfig(
        env_id=args.env,
        algo=args.algo,
        leaves=args.leaves,
        features=args.features,
        steps=args.steps,
        seed=args.seed,
        eval_every=args.eval_every,
        eval_episodes=args.eval_episodes,
        validation_episodes=args.validation_episodes,
        keep_best=args.keep_best,
        stop_return=args.stop_return,
        learning_starts=args.learning_starts,
        batch_size=args.batch_size,
        learning_rate=args.lr,
        gumbel=args.gumbel,
        l1=args.l1,
        actor=args.actor,
        leaf_lr=args.leaf_lr,
        node_lr=args.node_lr,
        alpha_init=args.alpha_init,
        argmax_tau=args.argmax_tau,
        credit=args.credit,
        split_init=args.split_init,
        log_std=args.log_std,
        critic=tuple(args.critic),
        gradient_steps=args.gradient_steps,
        ent_coef_init=args.ent_coef_init,
        target_entropy=args.target_entropy,
    )
    with _usage_errors():
        summary = train_run(config, args.output, stream=None if args.quiet else sys.stderr)
    final = summary["final"]
    if args.json:
        print_json(
            {
                "run": args.output,
                "train_seconds": summary["train_seconds"],
                "env_steps_per_second": summary["env_steps_per_second"],
                "torch_returns": final.get("torch"),
                "ir_returns": final.get("ir"),
                "torch_float32_returns": final["torch_float32"],
                "near_threshold_steps": final.get("near_threshold_steps"),
            }
        )
        return 0
    what = f"a {args.leaves}-leaf tree" if args.actor == "tree" else "an MLP actor"
    stopped = (
        ""
        if summary["steps_trained"] == args.steps
        else f" (stopped early: validation return reached {args.stop_return:g})"
    )
    print(
        f"trained {args.algo} with {what} on {args.env}: {summary['steps_trained']} steps in "
        f"{summary['train_seconds']:.1f} s ({summary['env_steps_per_second']:.0f} steps/s)"
        f"{stopped}"
    )
    if summary["kept_step"] != summary["steps_trained"]:
        print(f"kept the tree of step {summary['kept_step']} (the best validation return)")
    f32 = final["torch_float32"]
    if "ir" in final:
        t, ir = final["torch"], final["ir"]
        print(
            f"evaluation return over {len(ir)} episodes: IR policy {_avg(ir)}, torch "
            f"tree in float64 {_avg(t)} ({final['near_threshold_steps']} observations "
            f"within 1e-9 of a threshold), float32 training model {_avg(f32)}"
        )
        files = "model.zip policy.json evaluations.json"
    else:
        print(f"evaluation return over {len(f32)} episodes: {_avg(f32)}")
        files = "model.zip evaluations.json"
    print(f"wrote {args.output}/: {files} config.json learning_curve.png")
    return 0


def _avg(values: list[float]) -> str:
    return f"{sum(values) / len(values):.1f}"


def _export(args: argparse.Namespace) -> int:
    from ..train import export_run

    with _usage_errors():
        policy = export_run(args.run_dir)
    write_policy(policy, args.output)
    return 0


def _rollout(args: argparse.Namespace) -> int:
    from ..train.rollout import record

    policy = load(args.policy)
    if args.plot is not None and not args.plot.endswith(".png"):
        raise UsageError(f"--plot writes a PNG: give a file name ending in .png, got {args.plot!r}")
    with _usage_errors():
        trace = record(policy, args.env, args.episodes, args.seed)
    summary = trace.summary()
    if args.record is not None:
        write_text(trace.csv(), args.record)
    if args.plot is not None:
        from ..review.plots import png, trace_plot

        write_bytes(png(trace_plot(trace)), args.plot)
    returns = summary["returns"]
    if args.json:
        print_json(
            {
                "env": args.env,
                "returns": returns,
                "mean": summary["mean_return"],
                "steps": summary["steps"],
                "steps_outside_domain": summary["steps_outside_domain"],
                "leaf_visits": summary["leaf_visits"],
            }
        )
        return 0
    for i, r in enumerate(returns):
        print(f"episode {i} (seed {args.seed + i}): return {r:.2f}")
    print(f"mean return over {len(returns)} episodes: {summary['mean_return']:.2f}")
    outside = summary["steps_outside_domain"]
    print(
        f"{outside} of {summary['steps']} steps had an observation outside the policy's "
        "declared domain" + (" (no verified property covers those)" if outside else "")
    )
    print(f"leaves used: {summary['leaves_visited']} of {summary['leaves']}")
    for path in (args.record, args.plot):
        if path not in (None, "-"):
            print(f"wrote {path}")
    return 0


def _distill(args: argparse.Namespace) -> int:
    from ..recipe import DistillConfig
    from ..train.distill import distill_run

    config = DistillConfig(
        env_id=args.env,
        expert=args.expert,
        leaves=args.leaves,
        features=args.features,
        seed=args.seed,
        iterations=args.iterations,
        samples=args.samples,
        epochs=args.epochs,
        restarts=args.restarts,
        validation_episodes=args.validation_episodes,
        eval_episodes=args.eval_episodes,
        finetune=args.finetune,
    )
    with _usage_errors():
        summary = distill_run(config, args.output, stream=None if args.quiet else sys.stderr)
    final = summary["final"]
    if args.json:
        print_json(
            {
                "run": args.output,
                "distill_seconds": summary["distill_seconds"],
                "expert_returns": final["expert"],
                "ir_returns": final["ir"],
                "torch_returns": final["torch"],
                "kept": final["kept"],
                "near_threshold_steps": final["near_threshold_steps"],
                "finetune": summary.get("finetune"),
            }
        )
        return 0
    rounds = summary["evaluations"]
    print(
        f"distilled {summary['expert']} into a {args.leaves}-leaf tree on {args.env}: "
        f"{len(rounds)} DAgger rounds, {rounds[-1]['samples']} labelled states, "
        f"{summary['distill_seconds']:.1f} s"
    )
    if "finetune" in summary:
        f = summary["finetune"]
        print(
            f"fine-tuned with SAC for {f['steps']} steps ({f['seconds']:.0f} s): validation "
            f"{f['validation_before']:.1f} -> {f['validation_after']:.1f}, "
            f"{'kept' if f['kept_finetuned'] else 'discarded (the distilled tree is kept)'}"
        )
    kept = "" if final["kept"] is None else f" ({final['kept']:.1%} of the expert's)"
    print(
        f"evaluation return over {len(final['ir'])} episodes: expert {_avg(final['expert'])}"
        f", IR policy {_avg(final['ir'])}{kept}, torch tree in float64 "
        f"{_avg(final['torch'])} ({final['near_threshold_steps']} observations within "
        f"1e-9 of a threshold)"
    )
    print(
        f"wrote {args.output}/: model.zip policy.json evaluations.json config.json "
        f"learning_curve.png"
    )
    return 0


def _demo(args: argparse.Namespace) -> int:
    from ..demo import DemoConfig, run_demo

    config = DemoConfig(
        env_id=args.env,
        leaves=args.leaves,
        features=args.features,
        steps=args.steps,
        seed=args.seed,
    )
    if args.properties is not None:
        config.properties = args.properties
    with _usage_errors():
        run_demo(args.output, config, progress=None if args.quiet else sys.stderr)
    return 0


def register(command: AddCommand, sub: Any) -> None:
    """Add ``train``, ``export`` and ``demo`` (no POLICY argument) to ``sub`` and
    ``rollout`` through ``command``."""

    from ..recipe import (
        ACTORS,
        CREDITS,
        DEMO_STEPS,
        LOG_STDS,
        SPLIT_INITS,
        DistillConfig,
        TrainConfig,
    )

    plain = partial(add_plain, sub)
    td = TrainConfig("")

    t = plain(
        "train",
        _train,
        "Train a tree policy with stable-baselines3 (SAC with an ICCT "
        "actor, or PPO with an IDCT) and write a run directory.",
    )
    t.add_argument("--env", required=True, help="Gymnasium environment id")
    t.add_argument(
        "--algo",
        choices=("sac", "ppo"),
        default="sac",
        help="sac (continuous actions, ICCT) or ppo (discrete actions, IDCT)",
    )
    t.add_argument("--leaves", type=int_at_least(1), default=4, help="leaves (a power of two)")
    t.add_argument(
        "--features",
        type=_features,
        default=2,
        help="features per leaf controller: 0 (static), e, or 'all' (complete)",
    )
    t.add_argument(
        "--steps",
        type=int_at_least(1),
        default=td.steps,
        help="environment steps (default: %(default)s)",
    )
    t.add_argument("--seed", type=int_at_least(0), default=0, help="seed of training")
    t.add_argument(
        "--eval-every",
        type=int_at_least(1),
        default=td.eval_every,
        metavar="STEPS",
        help="steps between validation evaluations (episode "
        "seeds 20000+; the learning curve; default: %(default)s)",
    )
    t.add_argument(
        "--validation-episodes",
        type=int_at_least(1),
        default=td.validation_episodes,
        metavar="N",
        help="episodes per validation evaluation (default: %(default)s)",
    )
    t.add_argument(
        "--keep-best",
        action=argparse.BooleanOptionalAction,
        default=td.keep_best,
        help="keep the tree of the best validation evaluation instead of the last "
        "(default: %(default)s)",
    )
    t.add_argument(
        "--stop-return",
        type=REAL,
        default=td.stop_return,
        metavar="R",
        help="stop once a validation evaluation's mean return reaches R (default: "
        "train all --steps)",
    )
    t.add_argument(
        "--eval-episodes",
        type=int_at_least(1),
        default=td.eval_episodes,
        metavar="N",
        help="final evaluation episodes (seeds 10000+, never used "
        "to choose anything; default: %(default)s)",
    )
    t.add_argument(
        "--actor",
        choices=ACTORS,
        default="tree",
        help="tree (ICCT/IDCT) or mlp (SB3's MLP: an expert to distill)",
    )
    t.add_argument(
        "--learning-starts",
        type=int_at_least(0),
        default=td.learning_starts,
        metavar="STEPS",
        help="SAC: random steps before learning (default: %(default)s)",
    )
    t.add_argument(
        "--batch-size", type=int_at_least(1), default=td.batch_size, help="default: %(default)s"
    )
    t.add_argument(
        "--lr",
        type=POSITIVE,
        default=td.learning_rate,
        help="learning rate (the critic's, and the actor's where not set below; "
        "default: %(default)s)",
    )
    sac = t.add_argument_group(
        "SAC with an ICCT actor (defaults: the recipe of bench/train_recipe.py)"
    )
    sac.add_argument(
        "--leaf-lr",
        type=POSITIVE,
        default=td.leaf_lr,
        metavar="LR",
        help="learning rate of the leaf controllers (default: %(default)s)",
    )
    sac.add_argument(
        "--node-lr",
        type=POSITIVE,
        default=td.node_lr,
        metavar="LR",
        help="learning rate of the decision nodes and leaf feature selectors "
        "(default: %(default)s; None: --lr)",
    )
    sac.add_argument(
        "--alpha-init",
        type=POSITIVE,
        default=td.alpha_init,
        metavar="A",
        help="initial node steepness (default: %(default)s)",
    )
    sac.add_argument(
        "--argmax-tau",
        type=POSITIVE,
        default=td.argmax_tau,
        metavar="T",
        help="temperature of the straight-through argmaxes (default: %(default)s)",
    )
    sac.add_argument(
        "--credit",
        choices=CREDITS,
        default=td.credit,
        help="leaf coefficients that learn: those of the chosen features, or "
        "all (each by its selector's softmax share; default: %(default)s)",
    )
    sac.add_argument(
        "--split-init",
        choices=SPLIT_INITS,
        default=td.split_init,
        help="thresholds as drawn, or moved to the median of the states the "
        "random steps visited (default: %(default)s)",
    )
    sac.add_argument(
        "--log-std",
        choices=LOG_STDS,
        default=td.log_std,
        help="a log-std per leaf or one shared (default: %(default)s)",
    )
    sac.add_argument(
        "--critic",
        type=int_at_least(1),
        nargs="+",
        default=list(td.critic),
        metavar="UNITS",
        help=f"hidden units of the Q networks (default: {' '.join(map(str, td.critic))})",
    )
    sac.add_argument(
        "--gradient-steps",
        type=int_at_least(1),
        default=td.gradient_steps,
        metavar="N",
        help="updates per environment step (default: %(default)s)",
    )
    sac.add_argument(
        "--ent-coef-init",
        type=POSITIVE,
        default=td.ent_coef_init,
        metavar="C",
        help="initial entropy coefficient (default: %(default)s)",
    )
    sac.add_argument(
        "--target-entropy",
        type=REAL,
        default=td.target_entropy,
        metavar="H",
        help="entropy target (default: %(default)s; None: -(action dims))",
    )
    t.add_argument("--gumbel", action="store_true", help="Gumbel-softmax argmax (ablation)")
    t.add_argument(
        "--l1",
        type=number_at_least(0),
        default=0.0,
        help="ICCT-L1-sparse penalty (needs --features all)",
    )
    t.add_argument("--json", action="store_true", help="print the summary as JSON")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.add_argument("-o", "--output", required=True, metavar="RUN_DIR")

    dd = DistillConfig("", "")
    x = plain(
        "distill",
        _distill,
        "Distill an expert policy into a tree by DAgger (ICCT for "
        "continuous actions, IDCT for discrete) and write a run directory.",
    )
    x.add_argument(
        "expert",
        metavar="EXPERT",
        help="a stable-baselines3 model file (SAC, "
        "TD3, PPO, A2C or DQN with an MLP policy; e.g. from 'icct train --actor "
        "mlp') or module:function, a Python function from a raw observation "
        "(float64 vector) to an action. A model file is read without unpickling: "
        "SB3's own load would unpickle the settings it stores (running any code "
        "the file carries); icct reads the weights as tensors and rebuilds the "
        "known policy classes, spaces and activations from their text, and "
        "refuses anything else. module:function imports that module, i.e. runs "
        "your code (the current directory is searched)",
    )
    x.add_argument("--env", required=True, help="Gymnasium environment id")
    x.add_argument(
        "--leaves",
        type=int_at_least(1),
        default=dd.leaves,
        help="leaves, a power of two (default: %(default)s)",
    )
    x.add_argument(
        "--features",
        type=_features,
        default=dd.features,
        help="features per leaf controller (continuous): 0, e, or 'all' (default: %(default)s)",
    )
    x.add_argument("--seed", type=int_at_least(0), default=dd.seed, help="seed of distillation")
    x.add_argument(
        "--iterations",
        type=int_at_least(0),
        default=dd.iterations,
        metavar="N",
        help="DAgger rounds after the expert's own (default: %(default)s)",
    )
    x.add_argument(
        "--samples",
        type=int_at_least(1),
        default=dd.samples,
        metavar="STEPS",
        help="environment steps labelled per round (default: %(default)s)",
    )
    x.add_argument(
        "--epochs",
        type=int_at_least(1),
        default=dd.epochs,
        help="gradient epochs per fit (default: %(default)s)",
    )
    x.add_argument(
        "--restarts",
        type=int_at_least(1),
        default=dd.restarts,
        metavar="N",
        help="trees fit per round (different seeds), the best on validation kept "
        "(default: %(default)s)",
    )
    x.add_argument(
        "--validation-episodes",
        type=int_at_least(1),
        default=dd.validation_episodes,
        metavar="N",
        help="episodes that pick the best round (default: %(default)s)",
    )
    x.add_argument(
        "--eval-episodes",
        type=int_at_least(1),
        default=dd.eval_episodes,
        metavar="N",
        help="final evaluation episodes (default: %(default)s)",
    )
    x.add_argument(
        "--finetune",
        type=int_at_least(0),
        default=dd.finetune,
        metavar="STEPS",
        help="SAC steps of fine-tuning after distillation (continuous actions; "
        "default: %(default)s)",
    )
    x.add_argument("--json", action="store_true", help="print the summary as JSON")
    x.add_argument("--quiet", action="store_true", help="no progress bar")
    x.add_argument("-o", "--output", required=True, metavar="RUN_DIR")

    e = plain("export", _export, "Export the tree of a training run to the IR (JSON).")
    e.add_argument("run_dir", metavar="RUN_DIR", help="a directory written by 'icct train'")
    e.add_argument("-o", "--output", metavar="FILE", help="output file (default: stdout)")

    d = plain(
        "demo",
        _demo,
        "The whole pipeline: train an ICCT, export it, render it, bound "
        "and verify it, generate C and Python and check them against the IR.",
    )
    d.add_argument(
        "--env",
        default="icct/InvertedPendulum-v5",
        help="Gymnasium environment id with a schema (default: %(default)s)",
    )
    d.add_argument("--leaves", type=int_at_least(1), default=4, help="leaves (a power of two)")
    d.add_argument(
        "--features", type=int_at_least(0), default=2, help="features per leaf controller"
    )
    d.add_argument(
        "--steps",
        type=int_at_least(1),
        default=DEMO_STEPS,
        help="training steps at most (default: %(default)s; on the default env "
        "training stops once a validation evaluation balances the pole for the "
        "whole episode)",
    )
    d.add_argument("--seed", type=int_at_least(0), default=0, help="seed of training")
    d.add_argument(
        "--properties",
        metavar="FILE",
        help="property file (default: the built-in pendulum properties for the "
        "default env, else each output within its action box)",
    )
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.add_argument(
        "-o",
        "--output",
        default="build/demo",
        metavar="DIR",
        help="where to write everything (default: %(default)s)",
    )

    r = command(
        "rollout",
        _rollout,
        "Drive a Gymnasium environment with the IR policy "
        "alone (the reference evaluator) and print the episode returns.",
    )
    r.add_argument("--env", required=True, help="Gymnasium environment id")
    r.add_argument("--episodes", type=int_at_least(1), default=5)
    r.add_argument(
        "--seed", type=int_at_least(0), default=0, help="seed of the first episode's reset"
    )
    r.add_argument(
        "--record",
        metavar="TRACE.csv",
        help="write every step (inputs, outputs, reward, leaf, in_domain) as CSV ('-': stdout)",
    )
    r.add_argument(
        "--plot",
        metavar="TRACE.png",
        help="draw the steps (inputs against their domain, outputs, leaf) as a PNG",
    )
    r.add_argument("--json", action="store_true")
