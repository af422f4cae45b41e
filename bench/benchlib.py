"""What the benchmark scripts share: the ICCT-shaped test trees and the timing loop."""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from icct.ir import Input, LinearLeaf, LinearOutput, Output, Policy, Split, Term, Transform


def icct_tree(
    rng: np.random.Generator, n_in: int = 12, depth: int = 4, bound: float | None = None
) -> Policy:
    """A complete linear-leaf tree in ICCT's heap order (node i: children 2i+1, 2i+2):
    2**depth leaves, 2 outputs with tanh_affine transforms, each leaf output linear in 2
    distinct features; inputs declared on [-bound, bound] (unbounded when None)."""
    n_splits = 2**depth - 1
    nodes: list[Any] = []
    for i in range(n_splits):
        op = "<=" if i % 2 == 0 else "<"
        nodes.append(Split(int(rng.integers(n_in)), op, float(rng.normal()), 2 * i + 1, 2 * i + 2))
    for _ in range(2**depth):
        outs = []
        for _ in range(2):
            features = rng.choice(n_in, size=2, replace=False)
            terms = tuple(Term(int(f), float(rng.normal())) for f in features)
            outs.append(LinearOutput(float(rng.normal()), terms))
        nodes.append(LinearLeaf(tuple(outs)))
    low, high = (None, None) if bound is None else (-bound, bound)
    inputs = [Input(f"s{i}", low=low, high=high) for i in range(n_in)]
    outputs = [
        Output("throttle", transform=Transform("tanh_affine", -1.0, 1.0)),
        Output("steer", transform=Transform("tanh_affine", -0.5, 0.5)),
    ]
    return Policy(f"icct{2**depth}", inputs, outputs, nodes, metadata={"source": "bench"})


def seconds_per_call(fn: Callable[[], Any], repeats: int, min_run: float) -> float:
    """Median seconds per call of ``fn`` over ``repeats`` runs, after a warm-up."""
    fn()
    loops = 1
    while True:
        start = time.perf_counter()
        for _ in range(loops):
            fn()
        elapsed = time.perf_counter() - start
        if elapsed >= min_run:
            break
        loops *= 2 if elapsed == 0 else max(2, min(100, math.ceil(1.2 * min_run / elapsed)))
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(loops):
            fn()
        runs.append((time.perf_counter() - start) / loops)
    return statistics.median(runs)
