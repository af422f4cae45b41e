"""``icct sweep``: many runs (seeds x tree sizes, distillations, PNT datasets) as Ray Tune
trials, with results.csv, summary.md and pareto.png.

The sweep file is read and checked before Ray is imported (icct.sweep.spec needs neither
torch nor Ray), so a bad file ends in one line and writes nothing.
"""

from __future__ import annotations

import argparse
import sys
from functools import partial
from typing import Any

from .common import AddCommand, UsageError, add_plain, int_at_least


def _sweep(args: argparse.Namespace) -> int:
    from ..sweep import check_trials, parse_sweep
    from ..sweep.runner import import_ray, run_sweep

    if args.address is not None and args.cpus is not None:
        raise UsageError("--cpus sets the CPUs of a local Ray; a cluster (--address) has its own")
    trials = parse_sweep(args.sweep)
    import_ray()  # missing Ray: say how to install it before torch loads for the checks
    check_trials(trials)
    found = run_sweep(
        trials,
        args.output,
        address=args.address,
        cpus=args.cpus,
        resume=args.resume,
        stream=None if args.quiet else sys.stderr,
    )
    ok = sum(1 for r in found.values() if r["status"] == "ok")
    failed = sum(1 for r in found.values() if r["status"] != "ok")
    missing = len(trials) - ok - failed
    print(
        f"{ok} of {len(trials)} trials finished, {failed} failed"
        + (f", {missing} not run (continue with --resume)" if missing else "")
    )
    print(
        f"wrote {args.output}/: results.csv summary.md pareto.png, runs/ (one run "
        f"directory per trial)"
    )
    return 1 if failed or missing else 0


def register(command: AddCommand, sub: Any) -> None:
    """Add ``sweep`` (it takes a sweep file, not a POLICY) to ``sub``."""
    del command
    s = partial(add_plain, sub)(
        "sweep",
        _sweep,
        "Run many training, distillation or PNT "
        "runs (lists of leaves, features and seeds crossed) as Ray "
        "Tune trials; write one run directory per trial, "
        "results.csv, summary.md and pareto.png.",
    )
    s.add_argument(
        "sweep",
        metavar="SWEEP.toml",
        help="the sweep file (see README, 'Sweeps'; bench/sweeps/table71.toml is an example)",
    )
    s.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="DIR",
        help="the sweep directory (new, or with --resume the one to continue)",
    )
    s.add_argument(
        "--address",
        metavar="ADDR",
        help="a Ray cluster to run on (ray.init's "
        "address, e.g. auto or ray://head:10001; default: a local Ray)",
    )
    s.add_argument(
        "--cpus",
        type=int_at_least(1),
        metavar="N",
        help="CPUs of the local Ray, i.e. trials at once (default: all)",
    )
    s.add_argument(
        "--resume",
        action="store_true",
        help="continue the sweep in DIR: run "
        "the trials without a result (never run, failed, or killed)",
    )
    s.add_argument("--quiet", action="store_true", help="no progress lines")
