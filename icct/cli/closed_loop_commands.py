"""``icct closed-loop``: bounded-horizon safety of a policy driving a plant model.

Exit 0 safe, 1 unsafe (with the float64-replayed trajectory), 3 unknown (with the reason),
2 bad input (DESIGN.md section 10).
"""

from __future__ import annotations

import argparse

from ..ir import load
from .common import AddCommand, UsageError, int_at_least, json_number, print_json

EXIT_UNSAFE = 1
EXIT_UNKNOWN = 3
_EXIT = {"safe": 0, "unsafe": EXIT_UNSAFE, "unknown": EXIT_UNKNOWN}


def cmd_closed_loop(args: argparse.Namespace) -> int:
    from verify.closed_loop import check_closed_loop, parse_init, parse_safe
    from verify.plants import PlantError, load_plant

    policy = load(args.policy)
    try:
        plant = load_plant(args.plant).bind(policy)
        init = parse_init(plant, args.init)
        safe = parse_safe(plant, args.safe)
    except PlantError as exc:
        raise UsageError(str(exc)) from None
    r = check_closed_loop(policy, plant, init, safe, args.horizon, method=args.method,
                          timeout=args.timeout)
    traj = None if r.trajectory is None else [[json_number(v) for v in x]
                                              for x in r.trajectory.tolist()]
    if args.json:
        print_json({"status": r.status, "method": r.method, "trajectory": traj,
                    "seconds": r.seconds, "step": r.step, "reason": r.reason})
        return _EXIT[r.status]
    print(f"{r.status}: {args.horizon} steps from the --init box ({r.seconds:.3g} s)")
    print(f"  method: {r.method}")
    if r.reason:
        print(f"  {'why' if r.status == 'unknown' else 'violation'}: {r.reason}")
    if traj is not None:
        print("  trajectory (" + ", ".join(plant.state) + "):")
        for k, x in enumerate(traj):
            print(f"    {k:3d}: " + ", ".join(format(v, ".6g") for v in x))
    return _EXIT[r.status]


def _seconds(text: str) -> float:
    try:
        t = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not t > 0 or t == float("inf"):
        raise argparse.ArgumentTypeError("must be a positive number of seconds")
    return t


def register(command: AddCommand) -> None:
    p = command("closed-loop", cmd_closed_loop,
                "Bounded-horizon safety of the policy driving a plant model: exit 0 safe, "
                "1 unsafe, 3 unknown.")
    p.add_argument("plant", metavar="PLANT.toml", help="plant model (TOML: state, A, B, ...)")
    p.add_argument("--init", required=True, metavar="BOX",
                   help="initial states: name=lo:hi for every state")
    p.add_argument("--safe", required=True, metavar="EXPR",
                   help="safe set over the state names, e.g. '-0.2 <= pole_angle <= 0.2'")
    p.add_argument("--horizon", required=True, type=int_at_least(0), metavar="N",
                   help="number of steps")
    p.add_argument("--method", choices=["bmc", "intervals"], default="bmc",
                   help="bmc: z3 bounded model checking (default); intervals: box "
                   "propagation (sound but incomplete, fast)")
    p.add_argument("--timeout", type=_seconds, default=60.0, metavar="S",
                   help="z3 time budget in seconds (default 60)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
