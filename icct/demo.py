"""The whole pipeline on one built-in environment (``icct demo``, ``make demo``).

Train an ICCT with SAC, export it to the IR, render it, bound its outputs, check the
property file, generate C (compiled and run when a C compiler is present) and Python, and
compare every generated controller with the reference evaluator bit for bit on inputs that
include every threshold and its neighbouring doubles. Ends with a summary that puts the
IR policy's evaluation return beside a float64 copy of the torch tree's on the same episodes
(identical unless an observation comes within 1e-9 of a threshold; the count is shown) and
the float32 training model's.

Imports torch (through ``icct.train``): only the ``demo`` command loads this module.
"""

from __future__ import annotations

import importlib.util
import json
import math
import shutil
import statistics
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from envs import schema_for
from export import generate_c, generate_python, to_text
from verify import PropertySet, check, load_properties, loads_properties, output_range

from .display import number
from .files import write_text_atomic
from .ir import ConstantLeaf, Policy, Split, evaluate, load, stats
from .recipe import DEMO_CRITIC, DEMO_STEPS
from .train import TrainConfig, TrainError, train_run

DEFAULT_ENV = "icct/InvertedPendulum-v5"
# Training stops at the first validation evaluation reaching the episode cap (every step
# earns 1, episodes end at 1000 steps): the pole stayed up on every validation episode.
STOP_RETURNS = {DEFAULT_ENV: 1000.0}
DEFAULT_PROPERTIES = Path(__file__).parent / "data" / "inverted_pendulum.props.toml"
PREFIX = "controller"

# Reads rows of N_IN doubles from in.bin; writes each row's status and outputs to out.bin.
_HARNESS = """#include <stdio.h>
#include "{prefix}.h"

int main(void)
{{
    double x[{n_in}], y[{n_out}];
    FILE *fi = fopen("in.bin", "rb"), *fo = fopen("out.bin", "wb");
    if (!fi || !fo) return 3;
    while (fread(x, sizeof(double), {n_in}, fi) == {n_in}) {{
        int status = {prefix}_eval(x, y);
        fwrite(&status, sizeof(int), 1, fo);
        fwrite(y, sizeof(double), {n_out}, fo);
    }}
    return fclose(fi) | fclose(fo);
}}
"""


@dataclass
class DemoConfig:
    """What the demo trains and checks."""

    env_id: str = DEFAULT_ENV
    leaves: int = 4
    features: int = 2
    steps: int = DEMO_STEPS  # at most: the default env stops once it balances (STOP_RETURNS)
    seed: int = 0
    properties: Path | None = None  # None: the pendulum file for the default env, else
    # one "within the action box" property per output
    probes: int = 5_000


@dataclass
class Stage:
    """Prints numbered stages as they start."""

    out: TextIO
    total: int
    done: int = field(default=0)

    def __call__(self, title: str) -> None:
        self.done += 1
        print(f"\n[{self.done}/{self.total}] {title}", file=self.out, flush=True)


def probes(policy: Policy, count: int, seed: int) -> np.ndarray:
    """Inputs drawn uniformly in the declared domain (unbounded sides: ±1e3 around the
    bound), then for every split one input at the threshold and at each neighbouring double."""
    rng = np.random.default_rng(seed)
    lows = np.array([-1e3 if i.low is None else i.low for i in policy.inputs], dtype=float)
    highs = np.array([1e3 if i.high is None else i.high for i in policy.inputs], dtype=float)
    lows = np.where(
        [i.low is None and i.high is not None for i in policy.inputs], highs - 2e3, lows
    )
    highs = np.where(
        [i.high is None and i.low is not None for i in policy.inputs], lows + 2e3, highs
    )
    rows = [rng.uniform(lows, highs, size=(count, len(policy.inputs)))]
    for node in policy.nodes:
        if not isinstance(node, Split):
            continue
        t = node.threshold
        for v in (math.nextafter(t, -math.inf), t, math.nextafter(t, math.inf)):
            row = rng.uniform(lows, highs)
            row[node.feature] = v
            rows.append(row[None, :])
    return np.concatenate(rows)


def _same(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Bitwise-equal doubles per row (0.0 and -0.0 differ; any NaN equals any NaN)."""
    bits_a = np.ascontiguousarray(a, dtype=np.float64).view(np.int64)
    bits_b = np.ascontiguousarray(b, dtype=np.float64).view(np.int64)
    return np.all((bits_a == bits_b) | (np.isnan(a) & np.isnan(b)), axis=1)


def run_c(policy: Policy, workdir: Path, X: np.ndarray) -> np.ndarray | None:
    """Generated C written to ``workdir``, compiled with ``cc -O2`` and run on ``X``;
    None when there is no C compiler."""
    workdir.mkdir(parents=True, exist_ok=True)
    for name, text in generate_c(policy, prefix=PREFIX).items():
        write_text_atomic(workdir / name, text)
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        return None
    n_in, n_out = len(policy.inputs), len(policy.outputs)
    write_text_atomic(workdir / "harness.c", _HARNESS.format(prefix=PREFIX, n_in=n_in, n_out=n_out))
    subprocess.run(
        [compiler, "-std=c99", "-O2", "-o", "harness", "harness.c", f"{PREFIX}.c", "-lm"],
        cwd=workdir,
        check=True,
        capture_output=True,
    )
    (workdir / "in.bin").write_bytes(np.ascontiguousarray(X, dtype=np.float64).tobytes())
    subprocess.run(["./harness"], cwd=workdir, check=True, timeout=60)
    record = np.dtype([("status", np.int32), ("y", np.float64, (n_out,))])
    return np.frombuffer((workdir / "out.bin").read_bytes(), dtype=record)["y"]


def run_python(policy: Policy, workdir: Path, X: np.ndarray) -> np.ndarray:
    """Generated Python written to ``workdir``, imported and run on ``X``."""
    ((name, text),) = generate_python(policy, prefix=PREFIX).items()
    workdir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(workdir / name, text)
    spec = importlib.util.spec_from_file_location(f"_icct_demo_{PREFIX}", workdir / name)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return np.array([module.evaluate(list(row))[1] for row in X], dtype=np.float64)


def _property_file(config: DemoConfig) -> Path | None:
    if config.properties is not None:
        return config.properties
    return DEFAULT_PROPERTIES if config.env_id == DEFAULT_ENV else None


def _check_properties(config: DemoConfig) -> None:
    """PropertyError now, not after training, when the property file does not fit the
    environment's inputs and outputs (checked against a stand-in policy with its names)."""
    schema = schema_for(config.env_id)
    if schema is None or not schema.outputs:
        raise TrainError(
            f"{config.env_id!r} has no schema with continuous outputs; the "
            f"demo needs one (e.g. {DEFAULT_ENV})"
        )
    path = _property_file(config)
    if path is not None:
        stand_in = Policy(
            name="schema",
            inputs=schema.inputs,
            outputs=schema.outputs,
            nodes=(ConstantLeaf((0.0,) * len(schema.outputs)),),
        )
        load_properties(stand_in, path)


def _properties(policy: Policy, config: DemoConfig) -> tuple[str, PropertySet]:
    """The property file's properties, or each output within its deployed transform's box."""
    path = _property_file(config)
    if path is not None:
        return str(path), load_properties(policy, path)
    lines = []
    for out in policy.outputs:
        t = out.transform
        if t.low is not None and t.high is not None:
            lines += [
                "[[property]]",
                f"name = {json.dumps(out.name + ' within its action box')}",
                f"guarantee = {json.dumps(f'{t.low!r} <= `{out.name}` <= {t.high!r}')}",
            ]
    return "each output within its action box", loads_properties(policy, "\n".join(lines))


def _mean(values: list[float]) -> str:
    spread = statistics.pstdev(values) if len(values) > 1 else 0.0
    return f"{statistics.mean(values):.1f} ± {spread:.1f}"


def run_demo(
    out_dir: str | Path,
    config: DemoConfig | None = None,
    out: TextIO = sys.stdout,
    progress: TextIO | None = sys.stderr,
) -> dict[str, Any]:
    """Run every stage, writing into ``out_dir``; returns the summary (also ``summary.json``).
    The settings, the output directory and the property file are checked before training,
    so a mistake in them fails at once."""
    config = config or DemoConfig()
    root = Path(out_dir)
    if root.exists() and not root.is_dir():
        raise TrainError(f"{str(root)!r} exists and is not a directory")
    train = TrainConfig(
        config.env_id,
        "sac",
        leaves=config.leaves,
        features=config.features,
        steps=config.steps,
        seed=config.seed,
        stop_return=STOP_RETURNS.get(config.env_id),
        critic=DEMO_CRITIC,
    )
    train.check()
    _check_properties(config)
    stage = Stage(out, 6)
    stage(
        f"training SAC ({list(DEMO_CRITIC)} critic) with a {config.leaves}-leaf ICCT "
        f"({config.features}-feature leaves) "
        f"on {config.env_id} for at most {config.steps} steps"
        + (
            f" (stops at a validation return of {STOP_RETURNS[config.env_id]:g})"
            if config.env_id in STOP_RETURNS
            else ""
        )
    )
    run = train_run(train, root / "run", stream=progress)
    policy = load(root / "run" / "policy.json")
    tree = stats(policy)
    print(
        f"wrote {root / 'run'}/ (model.zip, policy.json, evaluations.json, learning_curve.png)",
        file=out,
    )

    stage("the exported tree in words")
    text = to_text(policy)
    write_text_atomic(root / "policy.txt", text)
    print(text.rstrip(), file=out)

    stage("exact output bounds over the declared domain")
    bounds = output_range(policy)
    for r in bounds:
        print(
            f"{r.output}: min {r.min.value!r} (leaf {r.min.leaf}), max {r.max.value!r} "
            f"(leaf {r.max.leaf})",
            file=out,
        )

    source, properties = _properties(policy, config)
    stage(f"checking {source}")
    results = check(policy, properties)
    for res in results:
        where = ""
        if res.counterexample is not None:
            where = " at " + ", ".join(
                f"{i.name}={number(v)}"
                for i, v in zip(policy.inputs, res.counterexample, strict=True)
            )
        print(
            f"{res.status:>8}  {res.name} ({res.method}, {res.seconds * 1e3:.0f} ms){where}",
            file=out,
        )

    stage("generated C and Python against the reference evaluator")
    X = probes(policy, config.probes, config.seed)
    reference = np.asarray(evaluate(policy, X), dtype=np.float64).reshape(len(X), -1)
    c_out = run_c(policy, root / "c", X)
    c_same = None if c_out is None else int(_same(c_out, reference).sum())
    py_same = int(_same(run_python(policy, root / "python", X), reference).sum())
    if c_same is None:
        print("no C compiler (cc/gcc) found: generated C written, not compiled", file=out)
    else:
        print(f"C (cc -O2): {c_same}/{len(X)} inputs give bit-identical outputs", file=out)
    print(f"Python: {py_same}/{len(X)} inputs give bit-identical outputs", file=out)

    stage("summary")
    final = run["final"]
    torch_r, ir_r, f32 = final["torch"], final["ir"], final["torch_float32"]
    counts = {s: sum(r.status == s for r in results) for s in ("proved", "violated", "unknown")}
    summary = {
        "env": config.env_id,
        "steps": run["steps_trained"],
        "kept_step": run["kept_step"],
        "train_seconds": run["train_seconds"],
        "return_torch": torch_r,
        "return_ir": ir_r,
        "return_torch_float32": f32,
        "near_threshold_steps": final["near_threshold_steps"],
        "leaves": tree.leaves,
        "depth": tree.depth,
        "features_used": list(tree.features_used),
        "bounds": {r.output: [r.min.value, r.max.value] for r in bounds},
        "properties": {r.name: r.status for r in results},
        "probes": len(X),
        "c_identical": c_same,
        "python_identical": py_same,
    }
    write_text_atomic(root / "summary.json", json.dumps(summary, indent=2) + "\n")
    rows = [
        (
            "environment",
            f"{config.env_id}, {run['steps_trained']} steps in {run['train_seconds']:.0f} s",
        ),
        (
            "evaluation return",
            f"IR {_mean(ir_r)} | torch tree in float64 {_mean(torch_r)} "
            f"({len(ir_r)} episodes, same seeds; "
            f"{final['near_threshold_steps']} observations within 1e-9 of "
            f"a threshold)",
        ),
        ("float32 model", f"{_mean(f32)} (the model as trained, float32 arithmetic)"),
        (
            "tree",
            f"{tree.leaves} leaves, depth {tree.depth}, uses "
            f"{', '.join(summary['features_used']) or 'no inputs'}",
        ),
        (
            "output bounds",
            "; ".join(f"{k} in [{lo:.4g}, {hi:.4g}]" for k, (lo, hi) in summary["bounds"].items()),
        ),
        ("properties", ", ".join(f"{n} {s}" for s, n in counts.items())),
        (
            "generated C",
            "not compiled (no cc)" if c_same is None else f"{c_same}/{len(X)} bit-identical",
        ),
        ("generated Python", f"{py_same}/{len(X)} bit-identical"),
        ("files", f"{root}/ (run/, policy.txt, c/, python/, summary.json)"),
    ]
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"  {key:<{width}}  {value}", file=out)
    return summary
