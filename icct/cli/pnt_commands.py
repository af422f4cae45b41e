"""``icct pnt``: train a Personalized Neural Tree on a demonstration dataset, re-evaluate a
run, and write one person's own tree.

torch is imported inside the handlers (through ``icct.pnt``), so other commands start
without it.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from functools import partial
from typing import Any

from .common import (
    AddCommand,
    Parser,
    UsageError,
    add_plain,
    int_at_least,
    print_json,
    write_policy,
)

DATASETS = ("lowdim", "scheduling", "taxi")


@contextmanager
def _usage_errors() -> Iterator[None]:
    """Bad dataset names, run directories and settings reported as usage errors."""
    try:
        yield
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _summary(metrics: dict[str, Any]) -> list[str]:
    lines = [
        f"held-out accuracy on {metrics['dataset']} ({metrics['scored_decisions']} "
        f"later decisions): PNT {metrics['accuracy']:.2%}, discretized "
        f"{metrics['accuracy_discretized']:.2%}, IR policy {metrics['accuracy_ir']:.2%}, "
        f"online (Algorithm 4) {metrics['accuracy_online']:.2%}"
    ]
    lines += [f"  baseline {name}: {acc:.2%}" for name, acc in metrics["baselines"].items()]
    return lines


def _train(args: argparse.Namespace) -> int:
    import torch

    from ..pnt.runs import train_run

    torch.set_num_threads(1)
    with _usage_errors():
        metrics = train_run(
            args.dataset,
            args.seed,
            args.output,
            quick=args.quick,
            epochs=args.epochs,
            baselines=not args.no_baselines,
            stream=None if args.quiet else sys.stderr,
            restarts=args.restarts,
        )
    if args.json:
        print_json(metrics)
    else:
        print("\n".join(_summary(metrics)))
        print(f"wrote {args.output}/: policy.json metrics.json embeddings.json model.pt")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    import torch

    from ..pnt.runs import evaluate_run

    torch.set_num_threads(1)
    with _usage_errors():
        metrics = evaluate_run(args.run_dir)
    if args.json:
        print_json(metrics)
    else:
        print("\n".join(_summary(metrics)))
    return 0


def _specialize(args: argparse.Namespace) -> int:
    from ..ir import prune, simplify
    from ..pnt.runs import person_tree

    with _usage_errors():
        policy = person_tree(args.run_dir, args.person)
    if args.prune:
        policy = simplify(prune(policy))
    write_policy(policy, args.output)
    return 0


def register(command: AddCommand, sub: Any) -> None:
    """Add the ``pnt`` group (train, evaluate, specialize) to ``sub``."""
    del command  # every pnt command takes a run directory, not a POLICY
    group = sub.add_parser(
        "pnt",
        help="Personalized Neural Trees (learning from heterogeneous demonstrators)",
        description="Personalized Neural Trees (chapter 6).",
    )
    pnt = group.add_subparsers(dest="pnt_command", metavar="SUBCOMMAND", parser_class=Parser)
    pnt.required = True

    plain = partial(add_plain, pnt)

    t = plain(
        "train",
        _train,
        "Train a PNT and the baselines on a generated dataset; write "
        "RUN_DIR/policy.json (the discretized PNT as IR) and RUN_DIR/metrics.json.",
    )
    t.add_argument(
        "--dataset", required=True, metavar="|".join(DATASETS), help="which generated dataset"
    )
    t.add_argument(
        "--seed", type=int_at_least(0), default=0, help="seed of the data and of training"
    )
    t.add_argument("--epochs", type=int_at_least(1), help="override the training epochs")
    t.add_argument(
        "--restarts",
        type=int_at_least(1),
        metavar="N",
        help="train from N initialisations and keep the best fit to the training "
        "demonstrators (default: the dataset's setting)",
    )
    t.add_argument("--quick", action="store_true", help="small dataset and budget")
    t.add_argument("--no-baselines", action="store_true", help="skip the baselines")
    t.add_argument("--json", action="store_true", help="print metrics.json")
    t.add_argument("--quiet", action="store_true", help="no progress bars")
    t.add_argument("-o", "--output", required=True, metavar="RUN_DIR")

    e = plain("evaluate", _evaluate, "Re-run the held-out protocol of a PNT run.")
    e.add_argument("run_dir", metavar="RUN_DIR")
    e.add_argument("--json", action="store_true")

    s = plain(
        "specialize",
        _specialize,
        "Write one person's own tree (the run's policy "
        "with their embedding fixed and folded away).",
    )
    s.add_argument("run_dir", metavar="RUN_DIR")
    s.add_argument("--person", required=True, metavar="train:I|heldout:I")
    s.add_argument(
        "--prune",
        action="store_true",
        help="also prune and simplify the tree on its declared domain",
    )
    s.add_argument("-o", "--output", metavar="FILE", help="output file (default: stdout)")
