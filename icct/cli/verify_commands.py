"""The verification commands: bounds, robustness, verify, switching (each imports the
analysis it runs, and numpy with it, when it runs).

``verify`` exits 0 when every property is proved, 1 when any is violated, 3 when none is
violated but some are unknown (docs/architecture.md, "The command line").
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from ..display import name_text, number, printable
from ..files import write_text_atomic
from ..ir import Policy, load
from ..specs import parse_allowed, parse_box, parse_values
from .common import (
    AddCommand,
    UsageError,
    count,
    int_at_least,
    json_number,
    json_text,
    named,
    print_json,
    with_unit,
    write_text,
)

if TYPE_CHECKING:
    import numpy as np

EXIT_VIOLATED = 1
EXIT_UNKNOWN = 3


def _point(policy: Policy, x: tuple[float, ...] | None) -> dict[str, float | None] | None:
    if x is None:
        return None
    return {inp.name: json_number(v) for inp, v in zip(policy.inputs, x, strict=True)}


def _output(policy: Policy, j: int, value: float) -> str:
    """``name = value unit`` of output ``j``, the value exact."""
    out = policy.outputs[j]
    return with_unit(f"{name_text(out.name)} = {number(value)}", out.unit)


def cmd_bounds(args: argparse.Namespace) -> int:
    from verify import output_range, reachable_actions

    policy = load(args.policy)
    box = parse_box(policy, args.box) if args.box else None
    if policy.is_discrete:
        actions = reachable_actions(policy, box)
        if args.json:
            print_json(
                {
                    "actions": [
                        {"name": a.action, "witness": _point(policy, a.witness), "leaf": a.leaf}
                        for a in actions
                    ]
                }
            )
            return 0
        print(f"actions taken in the region ({len(actions)} of {len(policy.actions or ())}):")
        for a in actions:
            print(f"  {name_text(a.action)}: e.g. at {named(policy, a.witness)} (leaf {a.leaf})")
        return 0
    ranges = output_range(policy, box)
    if args.json:
        print_json(
            {
                "outputs": [
                    {
                        "name": r.output,
                        "min": json_number(r.min.value),
                        "max": json_number(r.max.value),
                        "argmin": _point(policy, r.min.witness),
                        "argmax": _point(policy, r.max.witness),
                        "min_leaf": r.min.leaf,
                        "max_leaf": r.max.leaf,
                        "min_open_end": r.min.open_end,
                        "max_open_end": r.max.open_end,
                        "method": r.method,
                    }
                    for r in ranges
                ]
            }
        )
        return 0
    print(
        f"deployed output bounds over {'the box' if box else 'the declared domain'} "
        f"({ranges[0].method if ranges else 'no outputs'}):"
    )
    for j, r in enumerate(ranges):
        span = f"{number(r.min.value)} .. {number(r.max.value)}"
        print(f"  {name_text(r.output)}: {with_unit(span, policy.outputs[j].unit)}")
        for label, ext in (("min", r.min), ("max", r.max)):
            note = (
                "  (next to an open end: in real arithmetic a limit, not attained)"
                if ext.open_end
                else ""
            )
            print(f"    {label} at {named(policy, ext.witness)} (leaf {ext.leaf}){note}")
    return 0


def cmd_robustness(args: argparse.Namespace) -> int:
    from verify import min_perturbation_batch

    from ..batch import read_inputs

    if (args.point is None) == (args.csv is None):
        raise UsageError("give exactly one of --point SPEC and --csv FILE")
    if args.csv is None and args.output is not None:
        raise UsageError("-o is for --csv results; one --point prints to stdout")
    policy = load(args.policy)
    if policy.is_discrete:
        raise UsageError(
            f"robustness measures a continuous output and {args.policy!r} is "
            "discrete; check its actions with a property "
            '(icct verify, e.g. action != "name")'
        )
    output, allowed = parse_allowed(policy, args.allowed)
    features = None
    if args.features is not None:
        features = [f.strip() for f in args.features.split(",")]
        if not all(features):
            raise UsageError(f"--features {args.features!r}: expected input names A,B,...")
    domain = parse_box(policy, args.domain) if args.domain else None
    if args.point is not None:
        values = parse_values(policy, args.point, finite=True, complete=True)
        X: list[list[float]] | np.ndarray = [[values[name] for name in policy.input_names]]
    else:
        X = read_inputs(policy, args.csv)
    results = min_perturbation_batch(
        policy,
        X,
        output,
        allowed,
        norm=args.norm,
        features=features,
        domain=domain,
        scale=args.scale,
    )
    if args.csv is not None:
        lines = [
            ",".join(
                [
                    *policy.input_names,
                    "radius",
                    "leaf",
                    "value",
                    *(f"witness_{n}" for n in policy.input_names),
                ]
            )
        ]
        for x, r in zip(X, results, strict=True):
            cells = [repr(float(v)) for v in x]
            cells += [
                "" if r.radius is None else repr(r.radius),
                "" if r.leaf is None else str(r.leaf),
                "" if r.value is None else repr(r.value),
            ]
            cells += [""] * len(x) if r.witness is None else [repr(v) for v in r.witness]
            lines.append(",".join(cells))
        write_text("\n".join(lines) + "\n", args.output)
        return 0
    r = results[0]
    if args.json:
        print_json(
            {
                "radius": None if r.radius is None else json_number(r.radius),
                "witness": _point(policy, r.witness),
                "leaf": r.leaf,
                "value": None if r.value is None else json_number(r.value),
                "norm": r.norm,
                "scale": r.scale,
                "method": r.method,
            }
        )
        return 0
    lo, hi = (
        "-inf" if allowed[0] is None else number(allowed[0]),
        "inf" if allowed[1] is None else number(allowed[1]),
    )
    j = policy.output_names.index(output)
    name = name_text(output)
    if r.radius is None:
        print(
            f"robust: no input of the domain within any distance takes {name} "
            f"outside [{lo}, {hi}] ({r.method})"
        )
        return 0
    norm = "∞" if args.norm == "inf" else args.norm
    unit = " (in fractions of each input's declared domain width)" if args.scale == "domain" else ""
    print(
        f"smallest L{norm} perturbation taking {name} outside [{lo}, {hi}]: "
        f"{number(r.radius)}{unit} ({r.method})"
    )
    assert r.witness is not None and r.value is not None
    print(f"  at {named(policy, r.witness)} (leaf {r.leaf}): {_output(policy, j, r.value)}")
    return 0


def _junit(policy_path: str, results: tuple[Any, ...], policy: Policy) -> str:
    import xml.etree.ElementTree as ET

    violated = sum(r.status == "violated" for r in results)
    unknown = sum(r.status == "unknown" for r in results)
    # XML 1.0 cannot hold most control characters at all: names are shown escaped
    suite = ET.Element(
        "testsuite",
        name=f"icct verify {printable(policy.name)}",
        tests=str(len(results)),
        failures=str(violated),
        errors=str(unknown),
        skipped="0",
        time=f"{sum(r.seconds for r in results):.6f}",
    )
    for r in results:
        case = ET.SubElement(
            suite,
            "testcase",
            classname=printable(policy.name),
            name=printable(r.name),
            time=f"{r.seconds:.6f}",
        )
        if r.status == "violated":
            failure = ET.SubElement(
                case, "failure", message=f"violated ({r.method})", type="violated"
            )
            failure.text = f"counterexample: {named(policy, r.counterexample)}"
        elif r.status == "unknown":
            reason = printable(r.reason or "")
            error = ET.SubElement(case, "error", message=f"unknown: {reason}", type="unknown")
            error.text = f"{r.method}: {reason}"
        elif r.vacuous:
            ET.SubElement(case, "properties").append(
                ET.Element("property", name="vacuous", value="true")
            )
            out = ET.SubElement(case, "system-out")
            out.text = f"proved vacuously: {printable(r.reason or '')}"
    root = ET.Element("testsuites")
    root.append(suite)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, "unicode") + "\n"


def _result_json(policy: Policy, r: Any) -> dict[str, Any]:
    doc: dict[str, Any] = {
        "name": r.name,
        "status": r.status,
        "vacuous": r.vacuous,
        "method": r.method,
        "counterexample": _point(policy, r.counterexample),
        "seconds": r.seconds,
        "leaf": r.leaf,
        "reason": r.reason,
    }
    if policy.is_discrete:
        doc["action"] = r.action
    else:
        doc["outputs"] = (
            None
            if r.outputs is None
            else {o.name: json_number(v) for o, v in zip(policy.outputs, r.outputs, strict=True)}
        )
    return doc


def cmd_verify(args: argparse.Namespace) -> int:
    from verify import check, load_properties

    policy = load(args.policy)
    props = load_properties(policy, args.properties)
    quiet = args.json == "-"
    width = max(len(printable(p.name)) for p in props.properties)
    if not quiet:
        print(
            f"{name_text(policy.name)}: {count(len(props.properties), 'property', 'properties')}"
            f" from {printable(args.properties)}"
        )

    def show(r: Any) -> None:
        if quiet:
            return
        status = "VACUOUS" if r.vacuous else r.status.upper()
        print(
            f"  {status:<9} {printable(r.name):<{width}}  {r.seconds * 1000:8.1f} ms  {r.method}",
            flush=True,
        )
        if r.status == "violated":
            print(f"            counterexample: {named(policy, r.counterexample)} (leaf {r.leaf})")
            if r.action is not None:
                print(f"            action = {name_text(r.action)}")
            elif r.outputs is not None:
                outs = ", ".join(_output(policy, j, v) for j, v in enumerate(r.outputs))
                print(f"            {outs}")
        elif r.reason:
            print(f"            {printable(r.reason)}")

    results = check(policy, props, method=args.method, on_result=show)
    proved = sum(r.status == "proved" for r in results)
    violated = sum(r.status == "violated" for r in results)
    unknown = len(results) - proved - violated
    vacuous = sum(r.vacuous for r in results)
    if not quiet:
        print(
            f"{proved} proved ({vacuous} vacuously), {violated} violated, {unknown} unknown"
            if vacuous
            else f"{proved} proved, {violated} violated, {unknown} unknown"
        )
    if args.json is not None:
        doc = {"policy": args.policy, "properties": [_result_json(policy, r) for r in results]}
        write_text(json_text(doc) + "\n", args.json)
    if args.junit is not None:
        write_text_atomic(args.junit, _junit(args.policy, results, policy))
    if violated or (args.strict and vacuous):
        return EXIT_VIOLATED
    return EXIT_UNKNOWN if unknown else 0


def cmd_switching(args: argparse.Namespace) -> int:
    from verify.switching import switching

    policy = load(args.policy)
    box = parse_box(policy, args.box) if args.box else None
    jumps = switching(policy, box)
    if args.top is not None:
        jumps = jumps[: args.top]
    if args.json:
        print_json(
            {
                "jumps": [
                    {
                        "output": j.output,
                        "low_leaf": j.low_leaf,
                        "high_leaf": j.high_leaf,
                        "feature": j.feature,
                        "at": j.at,
                        "jump": json_number(j.jump),
                        "bound": json_number(j.bound),
                        "exact": j.exact,
                        "witness": _point(policy, j.witness),
                    }
                    for j in jumps
                ]
            }
        )
        return 0
    if not jumps:
        print("no neighbouring leaves: the policy is one leaf on this region")
        return 0
    for j in jumps:
        unit = policy.outputs[policy.output_names.index(j.output)].unit
        bound = "" if j.exact else f" (at most {with_unit(number(j.bound), unit)})"
        print(
            f"{name_text(j.output)}: jumps {with_unit(number(j.jump), unit)}{bound} between "
            f"leaves {j.low_leaf} and {j.high_leaf} where {name_text(j.feature)} crosses "
            f"{number(j.at)}, at {named(policy, j.witness)}"
        )
    return 0


def register(command: AddCommand) -> None:
    p = command(
        "bounds",
        cmd_bounds,
        "Exact min and max of every deployed output over a box (discrete: the actions).",
    )
    p.add_argument(
        "--box",
        metavar="SPEC",
        help="name=lo:hi,... narrowing the declared domain (empty side: unbounded)",
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")

    p = command(
        "robustness",
        cmd_robustness,
        "Smallest input change that takes an output outside an allowed range.",
    )
    p.add_argument("--point", metavar="SPEC", help="the input, every name=value")
    p.add_argument(
        "--csv",
        metavar="FILE",
        help="many points: a CSV whose header names the inputs (results as CSV, one row per point)",
    )
    p.add_argument(
        "--allowed",
        required=True,
        metavar="OUTPUT=LO:HI",
        help="the output and its allowed range, e.g. force=-1:1 (closed; an empty "
        "side is unbounded)",
    )
    p.add_argument(
        "--norm",
        choices=["inf", "1", "2"],
        default="inf",
        help="distance (default inf: the largest change of any one input)",
    )
    p.add_argument("--features", metavar="A,B", help="only these inputs may change (default: all)")
    p.add_argument(
        "--scale",
        choices=["units", "domain"],
        default="units",
        help="measure each input's change in its own unit (default) or as a "
        "fraction of its declared domain width (every input that may move "
        "needs a finite domain)",
    )
    p.add_argument(
        "--domain",
        metavar="SPEC",
        help="narrow the declared domain the perturbed input must stay in",
    )
    p.add_argument(
        "-o",
        "--output",
        metavar="FILE",
        help="with --csv: write the results here (default: stdout)",
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")

    p = command(
        "verify",
        cmd_verify,
        "Check a property file: exit 0 all proved, 1 some violated, 3 some unknown.",
    )
    p.add_argument("properties", metavar="PROPS.toml", help="property file (TOML)")
    p.add_argument("--json", metavar="FILE", help="write the results as JSON ('-': stdout only)")
    p.add_argument("--junit", metavar="FILE", help="write JUnit XML: one test case per property")
    p.add_argument(
        "--method",
        choices=["auto", "box", "lp", "smt"],
        default="auto",
        help="box: exact leaf-box bounds (box-shaped properties); lp: exact LPs per "
        "leaf (linear properties); smt: z3; auto: box, then lp, then z3 (default)",
    )
    p.add_argument(
        "--strict",
        action="store_true",
        help="a vacuous proof (no input of the domain meets the assumption) counts "
        "as a failure: exit 1",
    )

    p = command(
        "switching", cmd_switching, "How far each output jumps between neighbouring leaves."
    )
    p.add_argument("--box", metavar="SPEC", help="name=lo:hi,... narrowing the declared domain")
    p.add_argument("--top", type=int_at_least(1), metavar="N", help="only the N largest jumps")
    p.add_argument("--json", action="store_true", help="machine-readable output")
