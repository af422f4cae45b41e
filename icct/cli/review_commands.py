"""The review commands: ``report`` (one self-contained HTML file) and ``studio`` (a local
web app that edits a tree and re-verifies it after every edit).

matplotlib, the closed-loop verifier, the environments and the web stack are imported
inside the handlers, so the other commands start without them.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..ir import Policy, load
from .common import AddCommand, UsageError, horizon_steps, int_at_least, write_text

# The closed-loop methods `icct report` passes on to verify.check_closed_loop.
CLOSED_LOOP_METHODS = ("auto", "polytopes", "bmc", "intervals")
NO_HORIZON = -1  # --horizon not given (None is "inf": forever)


def _axes(policy: Policy, text: str | None) -> tuple[str, str] | None:
    if text is None:
        return None
    names = [n.strip() for n in text.split(",")]
    if len(names) != 2 or names[0] == names[1]:
        raise UsageError(f"--map: expected two different input names A,B, got {text!r}")
    for n in names:
        policy.input_index(n)
    return names[0], names[1]


def _closed_loop(args: argparse.Namespace, policy: Policy) -> Any:
    given = [
        args.plant is not None,
        args.init is not None,
        args.safe is not None,
        args.horizon is not NO_HORIZON,
    ]
    if not any(given):
        return None
    if not all(given):
        raise UsageError("a closed-loop section needs all of --plant, --init, --safe and --horizon")
    from verify.closed_loop import check_closed_loop, parse_init, parse_safe
    from verify.plants import load_plant

    from ..review.report import ClosedLoop

    plant = load_plant(args.plant).bind(policy)
    init = parse_init(plant, args.init)
    safe = parse_safe(plant, args.safe)
    steps = "forever" if args.horizon is None else f"{args.horizon} steps"
    print(
        f"checking the closed loop ({steps}, {args.closed_loop_method})...",
        file=sys.stderr,
        flush=True,
    )
    result = check_closed_loop(
        policy, plant, init, safe, args.horizon, method=args.closed_loop_method
    )
    return ClosedLoop(args.plant, args.init, args.safe, args.horizon, plant.state, result)


def record_trace(policy: Policy, env_id: str, episodes: int, seed: int) -> Any:
    """Rollouts of ``policy`` in ``env_id`` with every step kept; training errors (a bad id,
    a policy that does not fit) as usage errors."""
    from ..train.rollout import record

    try:
        return record(policy, env_id, episodes, seed)
    except ValueError as exc:  # gymnasium's own refusals of a bad id or space
        raise UsageError(str(exc)) from None


def load_property_set(policy: Policy, path: str | None) -> Any:
    if path is None:
        return None
    from verify import load_properties

    return load_properties(policy, path)


def cmd_report(args: argparse.Namespace) -> int:
    from ..review.report import build_report

    policy = load(args.policy)
    props = load_property_set(policy, args.properties)
    axes = _axes(policy, args.map)
    closed = _closed_loop(args, policy)
    trace = None
    if args.env is not None:
        print(f"running {args.episodes} episodes of {args.env}...", file=sys.stderr, flush=True)
        trace = record_trace(policy, args.env, args.episodes, args.seed)
    html = build_report(
        policy, properties=props, source=args.policy, closed_loop=closed, trace=trace, axes=axes
    )
    write_text(html, args.output)
    if args.output not in (None, "-"):
        print(f"wrote {args.output}")
    return 0


def cmd_studio(args: argparse.Namespace) -> int:
    from ..review.studio.server import serve
    from ..review.studio.session import Session, default_save_path

    policy = load(args.policy)
    props_text = None
    if args.properties is not None:
        load_property_set(policy, args.properties)  # bad files fail here, before serving
        props_text = Path(args.properties).read_text(encoding="utf-8")
    if args.env is not None:
        from envs import schema_for

        try:
            schema_for(args.env)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    save = args.output or str(default_save_path(args.policy))
    session = Session(
        policy,
        props_text=props_text,
        props_source=args.properties,
        save_path=save,
        source=args.policy,
        env_id=args.env,
    )
    return serve(session, port=args.port, open_browser=not args.no_browser)


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number, got {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"a port is 0..65535 (0: any free port), got {value}")
    return value


def register(command: AddCommand) -> None:
    p = command(
        "report",
        cmd_report,
        "Write one self-contained HTML review report: the tree, its rules, exact "
        "bounds, every property's verdict, switching jumps, and optionally the closed "
        "loop and rollouts.",
    )
    p.add_argument("--properties", metavar="FILE", help="property file (TOML) to verify")
    p.add_argument("--plant", metavar="PLANT.toml", help="closed loop: the plant model")
    p.add_argument("--init", metavar="BOX", help="closed loop: initial states name=lo:hi,...")
    p.add_argument("--safe", metavar="EXPR", help="closed loop: the safe set")
    p.add_argument(
        "--horizon",
        type=horizon_steps,
        default=NO_HORIZON,
        metavar="N|inf",
        help="closed loop: number of steps, or inf (a forward-invariant set)",
    )
    p.add_argument(
        "--closed-loop-method",
        choices=CLOSED_LOOP_METHODS,
        default="auto",
        help="closed loop: as `icct closed-loop --method` (default: %(default)s)",
    )
    p.add_argument(
        "--env",
        metavar="ID",
        help="also roll the policy out in this Gymnasium environment and summarise the episodes",
    )
    p.add_argument(
        "--episodes",
        type=int_at_least(1),
        default=5,
        help="with --env: episodes (default: %(default)s)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="with --env: seed of the first episode (default: %(default)s)",
    )
    p.add_argument(
        "--map",
        metavar="A,B",
        help="the two inputs of the output map (default: the two the tree uses most)",
    )
    p.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="REPORT.html",
        help="where to write the report ('-': stdout)",
    )

    p = command(
        "studio",
        cmd_studio,
        "Open the review studio: a local web page that edits the tree (thresholds, "
        "operators, leaf laws, pruning) and re-verifies after every edit.",
    )
    p.add_argument("--properties", metavar="FILE", help="property file (TOML) to re-verify")
    p.add_argument("--env", metavar="ID", help="Gymnasium environment for rollouts on request")
    p.add_argument(
        "--port", type=_port, default=0, help="port on 127.0.0.1 (default: any free port)"
    )
    p.add_argument("--no-browser", action="store_true", help="only print the address")
    p.add_argument(
        "-o",
        "--output",
        metavar="SAVED.json",
        help="where Save writes the edited policy (default: POLICY.edited.json beside the policy)",
    )
