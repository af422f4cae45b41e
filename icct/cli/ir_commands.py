"""The commands that inspect and rewrite a policy: info, eval, prune, specialize.

The evaluator and pruning need numpy: they are imported inside the handlers that use
them, so ``icct info`` starts without it.
"""

from __future__ import annotations

import argparse
import itertools
from typing import Any

from ..display import free_text, name_text, number, printable, unit_text
from ..ir import Policy, Split, digest, load, reachable, simplify, specialize, stats
from ..specs import parse_box, parse_values
from .common import (
    AddCommand,
    UsageError,
    count,
    fmt,
    json_number,
    print_json,
    with_unit,
    write_policy,
    write_text,
)


def _reachable_leaves(policy: Policy) -> list[int]:
    reached = reachable(policy)
    return [i for i in policy.leaf_ids() if i in reached]


def _bracket(unit: str) -> str:
    return f" [{unit_text(unit)}]" if unit else ""


def cmd_info(args: argparse.Namespace) -> int:
    policy = load(args.policy)
    s = stats(policy)
    live = _reachable_leaves(policy)
    if args.json:
        print_json(
            {
                "name": policy.name,
                "sha256": digest(policy),
                "depth": s.depth,
                "leaves": s.leaves,
                "reachable_leaves": len(live),
                "splits": s.splits,
                "inputs": list(policy.input_names),
                "outputs": list(policy.output_names),
                "actions": None if policy.actions is None else list(policy.actions),
                "features_used": list(s.features_used),
                "active_parameters": s.active_parameters,
            }
        )
        return 0
    print(
        f"policy {name_text(policy.name)}"
        + (f": {free_text(policy.description)}" if policy.description else "")
    )
    print(
        f"  depth {s.depth}, {count(s.leaves, 'leaf', 'leaves')} ({s.constant_leaves} "
        f"constant, {s.linear_leaves} linear, {s.categorical_leaves} categorical), "
        f"{count(s.splits, 'split')}, {count(s.active_parameters, 'active parameter')}"
    )
    reached = set(live)
    dead = [i for i in policy.leaf_ids() if i not in reached]
    if dead:
        which = (
            f"leaf {dead[0]} is" if len(dead) == 1 else f"leaves {', '.join(map(str, dead))} are"
        )
        print(
            f"  {len(live)} of {count(s.leaves, 'leaf', 'leaves')} reachable in the "
            f"declared domain: {which} never reached (`icct prune` removes "
            f"{'it' if len(dead) == 1 else 'them'})"
        )
    print("inputs (declared domain, closed):")
    used = set(s.features_used)
    for inp in policy.inputs:
        role = "" if inp.role == "state" else f" role={inp.role}"
        note = "" if inp.name in used else "  (not used)"
        about = f"  ({free_text(inp.description)})" if inp.description else ""
        print(
            f"  {name_text(inp.name)}{_bracket(inp.unit)}: {fmt(inp.low)} .. "
            f"{fmt(inp.high)}{role}{note}{about}"
        )
    if policy.actions is not None:
        print(f"actions: {', '.join(map(name_text, policy.actions))}")
    else:
        print("outputs (deployed transform):")
        for out in policy.outputs:
            t = out.transform
            how = "identity" if t.kind == "identity" else f"{t.kind} [{fmt(t.low)}, {fmt(t.high)}]"
            about = f"  ({free_text(out.description)})" if out.description else ""
            print(f"  {name_text(out.name)}{_bracket(out.unit)}: {how}{about}")
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    from ..batch import read_inputs, results_csv
    from ..ir import evaluate, in_domain, path

    if (args.input is None) == (args.csv is None):
        raise UsageError("give exactly one of --input SPEC and --csv FILE")
    policy = load(args.policy)
    if args.csv is None and args.output is not None:
        raise UsageError("-o is for --csv results; one --input prints to stdout")
    if args.csv is not None:
        if args.json:
            raise UsageError("--json is for one --input; --csv writes CSV")
        write_text(results_csv(policy, read_inputs(policy, args.csv)), args.output)
        return 0
    values = parse_values(policy, args.input, finite=False, complete=True)
    x = [values[name] for name in policy.input_names]
    visited = path(policy, x)
    leaf = visited[-1]
    inside = in_domain(policy, x)
    result = evaluate(policy, x)
    if args.json:
        doc: dict[str, Any]
        if policy.actions is not None:
            doc = {"action": policy.actions[result]}
        else:
            doc = {
                "outputs": {
                    o.name: json_number(v) for o, v in zip(policy.outputs, result, strict=True)
                }
            }
        doc.update({"leaf": leaf, "in_domain": inside, "path": visited})
        print_json(doc)
        return 0
    for node_id, nxt in itertools.pairwise(visited):
        split = policy.nodes[node_id]
        assert isinstance(split, Split)
        inp = policy.inputs[split.feature]
        holds = nxt == split.true
        print(
            f"node {node_id}: {name_text(inp.name)} = {number(x[split.feature])} {split.op} "
            f"{number(split.threshold)} is {'true' if holds else 'false'} -> node {nxt}"
        )
    print(
        f"leaf {leaf}"
        + (
            ""
            if inside
            else "  (input is outside the declared domain: no verified property covers it)"
        )
    )
    if policy.actions is not None:
        print(f"action = {name_text(policy.actions[result])}")
    else:
        for out, v in zip(policy.outputs, result, strict=True):
            print(with_unit(f"{name_text(out.name)} = {number(v)}", out.unit))
    return 0


def _report_rewrite(args: argparse.Namespace, before: Policy, after: Policy) -> int:
    write_policy(after, args.output)
    a, b = stats(before), stats(after)
    summary = {
        "nodes_before": a.nodes,
        "nodes_after": b.nodes,
        "leaves_before": a.leaves,
        "leaves_after": b.leaves,
        "inputs_after": list(after.input_names),
        "output": args.output,
    }
    if args.json:
        print_json(summary)
    elif args.output not in (None, "-"):
        print(
            f"{count(a.nodes, 'node')} ({count(a.leaves, 'leaf', 'leaves')}) -> "
            f"{count(b.nodes, 'node')} ({count(b.leaves, 'leaf', 'leaves')}); "
            f"wrote {printable(args.output)}"
        )
    return 0


def _needs_file_for_json(args: argparse.Namespace) -> None:
    if args.json and args.output in (None, "-"):
        raise UsageError("--json prints a summary: give -o FILE for the policy itself")


def cmd_prune(args: argparse.Namespace) -> int:
    from ..ir import prune

    _needs_file_for_json(args)
    policy = load(args.policy)
    domain = parse_box(policy, args.domain) if args.domain else None
    result = prune(policy, domain)
    if args.simplify:
        result = simplify(result)
    return _report_rewrite(args, policy, result)


def cmd_specialize(args: argparse.Namespace) -> int:
    _needs_file_for_json(args)
    policy = load(args.policy)
    fixed = parse_values(policy, args.fix, finite=True, complete=False)
    result = specialize(policy, fixed)
    if args.prune:
        from ..ir import prune

        result = simplify(prune(result))
    return _report_rewrite(args, policy, result)


def register(command: AddCommand) -> None:
    def rewrite_outputs(p: argparse.ArgumentParser) -> None:
        """Options of the commands that write a new policy."""
        p.add_argument(
            "-o", "--output", metavar="FILE", help="write the result here (default: stdout)"
        )
        p.add_argument("--json", action="store_true", help="print a summary as JSON (needs -o)")

    p = command("info", cmd_info, "Show a policy's inputs, outputs and size.")
    p.add_argument("--json", action="store_true", help="machine-readable output")

    p = command("eval", cmd_eval, "Evaluate a policy on one input (deployed outputs).")
    p.add_argument(
        "--input", metavar="SPEC", help="every input as name=value,... (nan and inf allowed)"
    )
    p.add_argument(
        "--csv",
        metavar="FILE",
        help="evaluate every row of a CSV file whose header names the inputs",
    )
    p.add_argument(
        "-o",
        "--output",
        metavar="FILE",
        help="with --csv: write the results here (default: stdout)",
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")

    p = command("prune", cmd_prune, "Contextual pruning: drop what no domain input reaches.")
    p.add_argument(
        "--domain",
        metavar="SPEC",
        help="narrow the declared domain: name=lo:hi,... (empty side: unbounded)",
    )
    p.add_argument(
        "--simplify", action="store_true", help="also merge splits whose two subtrees are identical"
    )
    rewrite_outputs(p)

    p = command(
        "specialize",
        cmd_specialize,
        "Fix some inputs and fold them away (e.g. a person embedding).",
    )
    p.add_argument("--fix", required=True, metavar="SPEC", help="name=value,... to fix")
    p.add_argument(
        "--prune",
        action="store_true",
        help="also prune and simplify the result on its declared domain",
    )
    rewrite_outputs(p)
