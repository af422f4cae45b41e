"""Hypothesis strategies for random valid policies and for inputs that probe them."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

from icct.ir import (
    CategoricalLeaf,
    ConstantLeaf,
    Input,
    LinearLeaf,
    LinearOutput,
    Output,
    Policy,
    Split,
    Term,
    Transform,
)

# Few distinct thresholds, so that repeated and already-decided splits are common.
THRESHOLDS = [-2.0, -1.0, -0.5, -0.0, 0.0, 0.25, 0.5, 1.0, 2.0, 1e-300, -3.5]
BOUNDS = [None, -2.0, -1.0, 0.0, 0.5, 1.0, 2.0]
COEFS = st.floats(-10, 10, allow_nan=False, allow_subnormal=False).filter(lambda c: c != 0)


@st.composite
def domains(draw: st.DrawFn, n: int) -> list[Input]:
    inputs = []
    for i in range(n):
        low, high = draw(st.sampled_from(BOUNDS)), draw(st.sampled_from(BOUNDS))
        if low is not None and high is not None and low > high:
            low, high = high, low
        role = draw(st.sampled_from(["state", "state", "embedding"]))
        inputs.append(Input(f"x{i}", "m", low, high, role))
    return inputs


@st.composite
def transforms(draw: st.DrawFn) -> Transform:
    kind = draw(st.sampled_from(["identity", "clip", "tanh_affine"]))
    if kind == "identity":
        return Transform()
    low = draw(st.floats(-5, 5, allow_nan=False))
    width = draw(st.floats(0.0 if kind == "clip" else 0.1, 5, allow_nan=False))
    return Transform(kind, low, low + width)


@st.composite
def leaves(draw: st.DrawFn, kind: str, n_in: int, n_out: int, n_act: int) -> object:
    if kind == "categorical":
        weights = draw(st.lists(st.integers(0, 4), min_size=n_act, max_size=n_act))
        if sum(weights) == 0:
            weights[draw(st.integers(0, n_act - 1))] = 1
        return CategoricalLeaf(tuple(w / sum(weights) for w in weights))
    if kind == "constant" or n_in == 0:
        return ConstantLeaf(tuple(draw(st.floats(-10, 10, allow_nan=False)) for _ in range(n_out)))
    outs = []
    for _ in range(n_out):
        feats = draw(st.lists(st.integers(0, n_in - 1), max_size=min(n_in, 3), unique=True))
        outs.append(
            LinearOutput(
                draw(st.floats(-5, 5, allow_nan=False)), tuple(Term(f, draw(COEFS)) for f in feats)
            )
        )
    return LinearLeaf(tuple(outs))


@st.composite
def policies(
    draw: st.DrawFn, discrete: bool | None = None, max_depth: int = 5, max_inputs: int = 4
) -> Policy:
    """A random valid policy: continuous (constant and linear leaves, all transforms)
    or discrete (categorical leaves), both split operators, any domain."""
    if discrete is None:
        discrete = draw(st.booleans())
    n_in = draw(st.integers(1, max_inputs))
    inputs = draw(domains(n_in))
    n_act = draw(st.integers(1, 4)) if discrete else 0
    n_out = 0 if discrete else draw(st.integers(1, 3))
    outputs = [Output(f"y{j}", "N", draw(transforms())) for j in range(n_out)]
    kinds = (
        ["categorical"]
        if discrete
        else draw(st.sampled_from([["constant"], ["linear"], ["constant", "linear"]]))
    )
    nodes: list[object] = []

    def grow(depth: int) -> int:
        k = len(nodes)
        nodes.append(None)
        if depth < max_depth and draw(st.integers(0, 9)) < 7:
            feature = draw(st.integers(0, n_in - 1))
            op = draw(st.sampled_from(["<=", "<"]))
            threshold = draw(st.sampled_from(THRESHOLDS) | st.floats(-3, 3, allow_nan=False))
            true = grow(depth + 1)
            false = grow(depth + 1)
            nodes[k] = Split(feature, op, threshold, true, false)
        else:
            nodes[k] = draw(leaves(draw(st.sampled_from(kinds)), n_in, n_out, n_act))
        return k

    grow(0)
    actions = [f"a{k}" for k in range(n_act)] if discrete else None
    return Policy("random", inputs, outputs, nodes, actions=actions)


def domain_samples(policy: Policy, rng: np.random.Generator, count: int) -> np.ndarray:
    """Random inputs inside the declared domain, with the domain ends over-represented."""
    X = np.empty((count, len(policy.inputs)))
    for i, inp in enumerate(policy.inputs):
        lo = -4.0 if inp.low is None else inp.low
        hi = 4.0 if inp.high is None else inp.high
        col = rng.uniform(lo, hi, count)
        ends = rng.random(count)
        col[ends < 0.05] = lo
        col[ends > 0.95] = hi
        X[:, i] = col
    return X


def threshold_probes(policy: Policy, rng: np.random.Generator, inside: bool = True) -> np.ndarray:
    """For every split: inputs exactly at its threshold and one ulp either side, the
    other coordinates random in the domain (rows outside the domain dropped if ``inside``)."""
    rows = []
    for node in policy.nodes:
        if isinstance(node, Split):
            t = node.threshold
            for v in (math.nextafter(t, -math.inf), t, math.nextafter(t, math.inf)):
                x = domain_samples(policy, rng, 3)
                x[:, node.feature] = v
                rows.append(x)
    if not rows:
        return np.empty((0, len(policy.inputs)))
    X = np.concatenate(rows)
    if inside:
        ok = np.ones(len(X), dtype=bool)
        for i, inp in enumerate(policy.inputs):
            if inp.low is not None:
                ok &= X[:, i] >= inp.low
            if inp.high is not None:
                ok &= X[:, i] <= inp.high
        X = X[ok]
    return X


def probes(policy: Policy, seed: int, count: int = 200) -> np.ndarray:
    """Random domain inputs plus every threshold and its float64 neighbours."""
    rng = np.random.default_rng(seed)
    return np.concatenate([domain_samples(policy, rng, count), threshold_probes(policy, rng)])
