"""``icct closed-loop``: safety of a policy driving a plant model, for N steps or forever.

Exit 0 safe, 1 unsafe (with the float64-replayed trajectory), 3 unknown (with the reason),
2 bad input (docs/architecture.md, "The command line").
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..display import name_text, number, printable
from ..files import write_atomic
from ..ir import load
from .common import (
    AddCommand,
    UsageError,
    horizon_steps,
    json_number,
    number_at_least,
    print_json,
)

EXIT_UNSAFE = 1
EXIT_UNKNOWN = 3
_EXIT = {"safe": 0, "unsafe": EXIT_UNSAFE, "unknown": EXIT_UNKNOWN}
_QUIET_SECONDS = 2.0  # progress lines start once a run has taken this long


class _Progress:
    """One line per step on stderr, once the run is longer than a few seconds (a terminal
    only: logs and pipes stay clean)."""

    def __init__(self) -> None:
        self.shown = False

    def __call__(self, step: int, horizon: int, pieces: int, seconds: float) -> None:
        if seconds < _QUIET_SECONDS or not sys.stderr.isatty():
            return
        self.shown = True
        sys.stderr.write(f"\r  step {step}/{horizon}: {pieces} pieces, {seconds:.1f} s\x1b[K")
        sys.stderr.flush()

    def done(self) -> None:
        if self.shown:
            sys.stderr.write("\r\x1b[K")
            sys.stderr.flush()


def cmd_closed_loop(args: argparse.Namespace) -> int:
    from verify.closed_loop import check_closed_loop, parse_init, parse_safe
    from verify.plants import load_plant

    policy = load(args.policy)
    plant = load_plant(args.plant).bind(policy)
    init = parse_init(plant, args.init)
    safe = parse_safe(plant, args.safe)
    states = _plot_states(plant.state, args.plot_states)
    progress = _Progress()
    try:
        r = check_closed_loop(
            policy,
            plant,
            init,
            safe,
            args.horizon,
            method=args.method,
            timeout=args.timeout,
            progress=progress,
            keep_sets=args.plot is not None,
        )
    finally:
        progress.done()
    if args.plot is not None:
        _write_plot(r, plant, safe, init, args.plot, states)
    steps = "forever" if args.horizon is None else f"{args.horizon} steps"
    traj = (
        None
        if r.trajectory is None
        else [[json_number(v) for v in x] for x in r.trajectory.tolist()]
    )
    if args.json:
        doc: dict[str, Any] = {
            "status": r.status,
            "method": r.method,
            "horizon": args.horizon,
            "trajectory": traj,
            "seconds": r.seconds,
            "step": r.step,
            "reason": r.reason,
            "state": list(plant.state),
            "steps": [{"step": s.step, "pieces": s.pieces, "seconds": s.seconds} for s in r.stats],
        }
        if r.invariant is not None:
            doc["invariant"] = r.invariant
        print_json(doc)
        return _EXIT[r.status]
    print(f"{r.status}: {steps} from the --init box ({r.seconds:.3g} s)")
    print(f"  method: {r.method}")
    if r.reason:
        label = {"unknown": "why", "safe": "note", "unsafe": "violation"}[r.status]
        print(f"  {label}: {printable(r.reason)}")
    if r.invariant is not None:
        print(
            f"  invariant: {len(r.invariant['b'])} half-spaces A x <= b over "
            f"({', '.join(name_text(s) for s in plant.state)}); --json gives A and b"
        )
    if r.stats:
        last = r.stats[-1]
        print(
            f"  pieces: {max(s.pieces for s in r.stats)} at most, {last.pieces} at step {last.step}"
        )
    if r.trajectory is not None:
        print("  trajectory (" + ", ".join(name_text(s) for s in plant.state) + "):")
        for k, x in enumerate(r.trajectory.tolist()):
            print(f"    {k:3d}: " + ", ".join(number(v) for v in x))
    if args.plot is not None:
        print(f"  picture: {printable(args.plot)}")
    return _EXIT[r.status]


def _plot_states(state: tuple[str, ...], spec: str | None) -> tuple[int, int]:
    from verify.plants import PlantError

    if spec is None:
        if len(state) < 2:
            raise PlantError("--plot needs two states; the plant has one")
        return 0, 1
    names = [s.strip() for s in spec.split(",")]
    if len(names) != 2 or names[0] == names[1]:
        raise PlantError(f"--plot-states takes two different state names, got {spec!r}")
    missing = [n for n in names if n not in state]
    if missing:
        raise PlantError(f"--plot-states: no state {missing[0]!r}; states are {', '.join(state)}")
    return state.index(names[0]), state.index(names[1])


def _write_plot(
    r: Any, plant: Any, safe: Any, init: Any, path: str, states: tuple[int, int]
) -> None:
    import tempfile  # here: every command would pay for it (~8 ms)

    from verify.closed_loop.plot import draw

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "plot.png"
        draw(r, plant, safe, init, out, states)
        try:
            write_atomic(path, out.read_bytes())
        except OSError as exc:
            raise UsageError(f"cannot write {path!r}: {exc.strerror or exc}") from None


def register(command: AddCommand) -> None:
    p = command(
        "closed-loop",
        cmd_closed_loop,
        "Safety of the policy driving a plant model, for N steps or forever: exit 0 "
        "safe, 1 unsafe, 3 unknown.",
    )
    p.add_argument("plant", metavar="PLANT.toml", help="plant model (TOML: state, A, B, ...)")
    p.add_argument(
        "--init", required=True, metavar="BOX", help="initial states: name=lo:hi for every state"
    )
    p.add_argument(
        "--safe",
        required=True,
        metavar="EXPR",
        help="safe set over the state names, e.g. '-0.2 <= pole_angle <= 0.2'",
    )
    p.add_argument(
        "--horizon",
        required=True,
        type=horizon_steps,
        metavar="N|inf",
        help="number of steps, or inf: safe forever (a forward-invariant polytope)",
    )
    p.add_argument(
        "--method",
        choices=["auto", "polytopes", "bmc", "intervals"],
        default="auto",
        help="polytopes: piecewise-affine reachability by LPs (exact up to "
        "rounding for identity/clip); bmc: z3 bounded model checking; intervals: "
        "box propagation (sound, incomplete, fast); auto: polytopes",
    )
    p.add_argument(
        "--timeout",
        type=number_at_least(0.0, strict=True),
        default=60.0,
        metavar="S",
        help="wall-clock budget of the whole command, in seconds",
    )
    p.add_argument(
        "--plot",
        metavar="FILE.png",
        help="draw the reachable sets, the safe set, the invariant and any "
        "counterexample, projected onto two states",
    )
    p.add_argument(
        "--plot-states",
        metavar="A,B",
        help="the two states drawn by --plot (default: the first two)",
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")
