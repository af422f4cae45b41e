"""The commands that learn and run tree policies: train, export, rollout.

torch and stable-baselines3 are imported inside the handlers, so every other command (and
``icct --help``) starts without them.
"""

from __future__ import annotations

import argparse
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
        raise argparse.ArgumentTypeError(f"expected a number of features >= 0 or 'all', "
                                         f"got {text!r}")
    return value


def _train(args: argparse.Namespace) -> int:
    from ..train import TrainConfig, train_run

    if args.l1 and args.features is not None:
        raise UsageError("--l1 needs complete leaves: add --features all")
    config = TrainConfig(env_id=args.env, algo=args.algo, leaves=args.leaves,
                         features=args.features, steps=args.steps, seed=args.seed,
                         eval_every=args.eval_every, eval_episodes=args.eval_episodes,
                         learning_starts=args.learning_starts, batch_size=args.batch_size,
                         learning_rate=args.lr, gumbel=args.gumbel, l1=args.l1)
    with _usage_errors():
        summary = train_run(config, args.output, stream=None if args.quiet else sys.stderr)
    torch_r, ir_r = summary["final"]["torch"], summary["final"]["ir"]
    if args.json:
        print_json({"run": args.output, "train_seconds": summary["train_seconds"],
                    "env_steps_per_second": summary["env_steps_per_second"],
                    "torch_returns": torch_r, "ir_returns": ir_r})
    else:
        print(f"trained {args.algo} with a {args.leaves}-leaf tree on {args.env}: "
              f"{args.steps} steps in {summary['train_seconds']:.1f} s "
              f"({summary['env_steps_per_second']:.0f} steps/s)")
        print(f"evaluation return over {len(torch_r)} episodes: torch model "
              f"{sum(torch_r) / len(torch_r):.1f}, IR policy {sum(ir_r) / len(ir_r):.1f}")
        print(f"wrote {args.output}/: model.zip policy.json evaluations.json "
              f"learning_curve.png")
    return 0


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
        raise UsageError(f"--plot writes a PNG: give a file name ending in .png, "
                         f"got {args.plot!r}")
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
        print_json({"env": args.env, "returns": returns, "mean": summary["mean_return"],
                    "steps": summary["steps"],
                    "steps_outside_domain": summary["steps_outside_domain"],
                    "leaf_visits": summary["leaf_visits"]})
        return 0
    for i, r in enumerate(returns):
        print(f"episode {i} (seed {args.seed + i}): return {r:.2f}")
    print(f"mean return over {len(returns)} episodes: {summary['mean_return']:.2f}")
    outside = summary["steps_outside_domain"]
    print(f"{outside} of {summary['steps']} steps had an observation outside the policy's "
          "declared domain" + (" (no verified property covers those)" if outside else ""))
    print(f"leaves used: {summary['leaves_visited']} of {summary['leaves']}")
    for path in (args.record, args.plot):
        if path not in (None, "-"):
            print(f"wrote {path}")
    return 0


def _demo(args: argparse.Namespace) -> int:
    from ..demo import DemoConfig, run_demo

    config = DemoConfig(env_id=args.env, leaves=args.leaves, features=args.features,
                        steps=args.steps, seed=args.seed)
    if args.properties is not None:
        config.properties = args.properties
    with _usage_errors():
        run_demo(args.output, config, progress=None if args.quiet else sys.stderr)
    return 0


def register(command: AddCommand, sub: Any) -> None:
    """Add ``train``, ``export`` and ``demo`` (no POLICY argument) to ``sub`` and
    ``rollout`` through ``command``."""

    plain = partial(add_plain, sub)

    t = plain("train", _train, "Train a tree policy with stable-baselines3 (SAC with an ICCT "
              "actor, or PPO with an IDCT) and write a run directory.")
    t.add_argument("--env", required=True, help="Gymnasium environment id")
    t.add_argument("--algo", choices=("sac", "ppo"), default="sac",
                   help="sac (continuous actions, ICCT) or ppo (discrete actions, IDCT)")
    t.add_argument("--leaves", type=int_at_least(1), default=4, help="leaves (a power of two)")
    t.add_argument("--features", type=_features, default=2,
                   help="features per leaf controller: 0 (static), e, or 'all' (complete)")
    t.add_argument("--steps", type=int_at_least(1), default=20_000, help="environment steps")
    t.add_argument("--seed", type=int_at_least(0), default=0, help="seed of training")
    t.add_argument("--eval-every", type=int_at_least(1), default=5_000, metavar="STEPS",
                   help="evaluate the tree every STEPS environment steps")
    t.add_argument("--eval-episodes", type=int_at_least(1), default=5, metavar="N",
                   help="episodes per evaluation")
    t.add_argument("--learning-starts", type=int_at_least(0), default=1_000, metavar="STEPS",
                   help="SAC: random steps before learning")
    t.add_argument("--batch-size", type=int_at_least(1), default=256, help="minibatch size")
    t.add_argument("--lr", type=number_at_least(0, strict=True), default=5e-4, help="learning rate")
    t.add_argument("--gumbel", action="store_true", help="Gumbel-softmax argmax (ablation)")
    t.add_argument("--l1", type=number_at_least(0), default=0.0,
                   help="ICCT-L1-sparse penalty (needs --features all)")
    t.add_argument("--json", action="store_true", help="print the summary as JSON")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.add_argument("-o", "--output", required=True, metavar="RUN_DIR")

    e = plain("export", _export, "Export the tree of a training run to the IR (JSON).")
    e.add_argument("run_dir", metavar="RUN_DIR", help="a directory written by 'icct train'")
    e.add_argument("-o", "--output", metavar="FILE", help="output file (default: stdout)")

    d = plain("demo", _demo, "The whole pipeline: train an ICCT, export it, render it, bound "
              "and verify it, generate C and Python and check them against the IR.")
    d.add_argument("--env", default="icct/InvertedPendulum-v5", help="Gymnasium environment "
                   "id with a schema (default: %(default)s)")
    d.add_argument("--leaves", type=int_at_least(1), default=4, help="leaves (a power of two)")
    d.add_argument("--features", type=int_at_least(0), default=2,
                   help="features per leaf controller")
    d.add_argument("--steps", type=int_at_least(1), default=15_000,
                   help="training steps (default: %(default)s, about 3 minutes)")
    d.add_argument("--seed", type=int_at_least(0), default=0, help="seed of training")
    d.add_argument("--properties", metavar="FILE",
                   help="property file (default: the built-in pendulum properties for the "
                   "default env, else each output within its action box)")
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.add_argument("-o", "--output", default="build/demo", metavar="DIR",
                   help="where to write everything (default: %(default)s)")

    r = command("rollout", _rollout, "Drive a Gymnasium environment with the IR policy "
                "alone (the reference evaluator) and print the episode returns.")
    r.add_argument("--env", required=True, help="Gymnasium environment id")
    r.add_argument("--episodes", type=int_at_least(1), default=5)
    r.add_argument("--seed", type=int, default=0, help="seed of the first episode's reset")
    r.add_argument("--record", metavar="TRACE.csv", help="write every step (inputs, outputs, "
                   "reward, leaf, in_domain) as CSV ('-': stdout)")
    r.add_argument("--plot", metavar="TRACE.png", help="draw the steps (inputs against their "
                   "domain, outputs, leaf) as a PNG")
    r.add_argument("--json", action="store_true")
