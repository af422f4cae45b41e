"""verify.check: leaf-box verdicts vs z3 verdicts vs an independent exact ground truth and
dense sampling, on hypothesis-generated trees; every counterexample replayed here with
icct.ir.evaluate and exact Fractions."""

from __future__ import annotations

import math
from collections import Counter
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from icct.ir import (
    Box,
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
    apply_transform,
    evaluate,
    leaf_index,
    load,
)
from tests.support.property_helpers import (
    Act,
    All,
    Bool,
    Chain,
    Cmp,
    Lin,
    Neg,
    Some,
    Spec,
    bounded,
    closed_box,
    columns,
    dec,
    dense_samples,
    env_of,
    float_down,
    float_leaf_boxes,
    float_up,
    num,
    prob_key,
    real_extremes,
    render,
    truth,
    var,
    vertex_extremes,
    violations,
)
from tests.support.strategies import policies
from verify import Property, PropertyError, PropertyResult, check, loads_properties, parse

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SETTINGS = settings(
    max_examples=120,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
WIDE = ("none", "none", "low", "high", "both", "eq")
DOMAIN_ENDS = st.sampled_from([-3.0, -2.0, -1.5, -1.0, 1.0, 1.5, 2.0, 3.0])


# ---------------------------------------------------------------------------- plumbing


def toml_file(
    props: list[tuple[str, Spec, Spec]],
    domain: dict[str, tuple[float, float]] | None = None,
    timeout: float | None = None,
) -> str:
    lines = []
    if domain:
        lines.append("[domain]")
        lines += [f'"{k}" = [{lo!r}, {hi!r}]' for k, (lo, hi) in domain.items()]
    for name, a, g in props:
        lines += [
            "[[property]]",
            f'name = "{name}"',
            f"assume = '{render(a)}'",
            f"guarantee = '{render(g)}'",
        ]
        if timeout is not None:
            lines.append(f"timeout = {timeout!r}")
    return "\n".join(lines) + "\n"


def region_of(policy: Policy, domain: dict[str, tuple[float, float]] | None) -> Box:
    lows = [None] * len(policy.inputs)
    highs = [None] * len(policy.inputs)
    for k, (lo, hi) in (domain or {}).items():
        i = policy.input_names.index(k)
        lows[i], highs[i] = lo, hi
    box = closed_box(policy, lows, highs)
    assert box is not None
    return box


def assert_replays(
    policy: Policy, region: Box, assume_: Spec, guarantee: Spec, result: PropertyResult
) -> None:
    """A violated result's counterexample, replayed independently."""
    assert result.status == "violated"
    x = result.counterexample
    assert x is not None and len(x) == len(policy.inputs)
    assert all(isinstance(v, float) and math.isfinite(v) for v in x)
    assert region.contains(np.array(x)), f"counterexample {x} is outside the region"
    env, action, finite = env_of(policy, x)
    assert truth(assume_, env), f"counterexample {x} does not meet the assumption"
    broken = not finite or not truth(guarantee, env, action)
    assert broken, f"counterexample {x} satisfies the guarantee {render(guarantee)}"
    assert result.leaf == leaf_index(policy, np.array(x))
    if policy.is_discrete:
        assert result.action == action
    else:
        y = evaluate(policy, np.array(x))
        assert result.outputs is not None
        np.testing.assert_array_equal(np.array(result.outputs), y)


def assert_sampling_consistent(
    policy: Policy,
    region: Box,
    assume_: Spec,
    guarantee: Spec,
    result: PropertyResult,
    rng: np.random.Generator,
) -> None:
    """A sampled input breaking the property means the verdict must not be 'proved'."""
    X = dense_samples(policy, region, rng)
    bad = violations(policy, X, assume_, guarantee)
    if len(bad):
        assert result.status != "proved", (
            f"proved, but {tuple(bad[0])} breaks {render(assume_)} => {render(guarantee)}"
        )


# ---------------------------------------------------------------------------- generators


def lower_double(c: Fraction, strict: bool) -> float:
    """Smallest double with x >= c (or x > c)."""
    d = float_up(c)
    return math.nextafter(d, math.inf) if strict and Fraction(d) == c else d


def upper_double(c: Fraction, strict: bool) -> float:
    d = float_down(c)
    return math.nextafter(d, -math.inf) if strict and Fraction(d) == c else d


@st.composite
def bounded_policies(
    draw: st.DrawFn, discrete: bool, max_depth: int = 4, max_inputs: int = 3
) -> Policy:
    policy = draw(policies(discrete=discrete, max_depth=max_depth, max_inputs=max_inputs))
    ends = [(draw(DOMAIN_ENDS), draw(DOMAIN_ENDS)) for _ in policy.inputs]
    return bounded(policy, [(min(e), max(e)) for e in ends])


@st.composite
def constants_near(draw: st.DrawFn, policy: Policy, i: int) -> Fraction:
    """A constant for input i: a split threshold on it (the boundary), a domain end,
    a short decimal (not a double), or a random double."""
    thresholds = [n.threshold for n in policy.nodes if isinstance(n, Split) and n.feature == i]
    inp = policy.inputs[i]
    options = [
        st.floats(inp.low, inp.high).map(Fraction),
        st.sampled_from(["0.1", "-0.3", "1.7", "-1.1", "0.25"]).map(Fraction),
        st.sampled_from([inp.low, inp.high]).map(Fraction),
    ]
    if thresholds:
        options.append(st.sampled_from(thresholds).map(Fraction))
    return draw(st.one_of(options))


def bound_spec(draw: st.DrawFn, name: str, op: str, c: Fraction) -> Spec:
    """``name op c`` in one of several equivalent spellings."""
    form = draw(st.integers(0, 3))
    flip = {"<=": ">=", "<": ">", ">=": "<=", ">": "<", "==": "=="}
    if form == 0:
        return Cmp(var(name), op, num(c))
    if form == 1:
        return Cmp(num(c), flip[op], var(name))
    if form == 2:
        return Cmp(var(name, -1), flip[op], num(-c))
    k = draw(st.sampled_from([Fraction(2), Fraction(1, 4), Fraction(5, 2)]))
    return Cmp(var(name, k), op, num(c * k))


@st.composite
def box_assumptions(
    draw: st.DrawFn,
    policy: Policy,
    region: Box,
    kinds: tuple[str, ...] = ("none", "low", "high", "both", "both", "eq"),
) -> tuple[Spec, Box | None]:
    """A box assumption (bounds on single inputs, strict or not) and the closed float box
    of the doubles of the region it admits (None: no double)."""
    parts: list[Spec] = []
    lows: list[float | None] = [iv.float_bounds()[0] for iv in region]
    highs: list[float | None] = [iv.float_bounds()[1] for iv in region]
    for i, inp in enumerate(policy.inputs):
        kind = draw(st.sampled_from(kinds))
        if kind == "none":
            continue
        if kind == "eq":
            c = draw(constants_near(policy, i))
            parts.append(bound_spec(draw, inp.name, "==", c))
            d = float(c)
            if Fraction(d) == c:
                lows[i], highs[i] = max(lows[i], d), min(highs[i], d)
            else:
                lows[i], highs[i] = 1.0, 0.0
            continue
        a, b = sorted([draw(constants_near(policy, i)), draw(constants_near(policy, i))])
        if kind in ("low", "both"):
            strict = draw(st.booleans())
            if kind == "both" and draw(st.booleans()):
                hstrict = draw(st.booleans())
                parts.append(
                    Chain(
                        (num(a), var(inp.name), num(b)),
                        ("<" if strict else "<=", "<" if hstrict else "<="),
                    )
                )
                lows[i] = max(lows[i], lower_double(a, strict))
                highs[i] = min(highs[i], upper_double(b, hstrict))
                continue
            parts.append(bound_spec(draw, inp.name, ">" if strict else ">=", a))
            lows[i] = max(lows[i], lower_double(a, strict))
        if kind in ("high", "both"):
            strict = draw(st.booleans())
            parts.append(bound_spec(draw, inp.name, "<" if strict else "<=", b))
            highs[i] = min(highs[i], upper_double(b, strict))
    if draw(st.integers(0, 9)) == 0:
        parts.append(Bool(True))
    spec: Spec = All(tuple(parts)) if len(parts) > 1 else parts[0] if parts else Bool(True)
    return spec, closed_box(policy, lows, highs)


@st.composite
def domains_for(draw: st.DrawFn, policy: Policy) -> dict[str, tuple[float, float]] | None:
    """Sometimes a [domain] table narrowing one input."""
    if draw(st.booleans()):
        return None
    i = draw(st.integers(0, len(policy.inputs) - 1))
    inp = policy.inputs[i]
    a, b = sorted([draw(st.floats(inp.low, inp.high)), draw(st.floats(inp.low, inp.high))])
    return {inp.name: (a, b)}


@st.composite
def output_constant(
    draw: st.DrawFn, extreme: float, sampled: list[float], real: Fraction | None = None
) -> Fraction:
    """Near the true extreme: exactly at it, its short repr (another rational unless
    the double is short), the extreme in exact real arithmetic (the float leaf sum may
    round past it), a tiny or small step from it, or a sampled output."""
    mode = draw(st.sampled_from(["at", "at", "repr", "real", "delta", "delta", "sample"]))
    if mode == "real" and real is not None:
        return real
    if mode in ("at", "real"):
        return Fraction(extreme)
    if mode == "repr":
        return Fraction(repr(extreme))
    if mode == "sample":
        return Fraction(draw(st.sampled_from(sampled)))
    step = draw(
        st.sampled_from([Fraction(1, 10**9), Fraction(1, 10**6), Fraction(1, 100), Fraction(3, 10)])
    )
    return Fraction(extreme) + draw(st.sampled_from([-1, 1])) * step


# ---------------------------------------------------------------------------- box shaped


@st.composite
def continuous_box_cases(draw: st.DrawFn):
    policy = draw(bounded_policies(discrete=False))
    domain = draw(domains_for(policy))
    region = region_of(policy, domain)
    props = []
    for k in range(draw(st.integers(1, 3))):
        a, box = draw(box_assumptions(policy, region))
        conjuncts: list[Spec] = []
        expected = True
        outs = draw(
            st.lists(st.integers(0, len(policy.outputs) - 1), min_size=1, max_size=3, unique=True)
        )
        for j in outs:
            name = policy.outputs[j].name
            if box is None:  # vacuous: any guarantee
                conjuncts.append(bound_spec(draw, name, "<=", Fraction(0)))
                continue
            lo, hi = vertex_extremes(policy, box, j)
            real = real_extremes(policy, box, j)
            rlo, rhi = real if real is not None else (None, None)
            rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
            X = dense_samples(policy, box, rng, count=20)
            sampled = [float(v) for v in evaluate(policy, X)[:, j]] or [lo]
            which = draw(st.sampled_from(["upper", "lower", "both", "eq"]))
            if which == "eq":
                c = Fraction(lo) if draw(st.booleans()) else draw(output_constant(hi, sampled))
                conjuncts.append(bound_spec(draw, name, "==", c))
                expected &= Fraction(lo) == Fraction(hi) == c
                continue
            if which in ("upper", "both"):
                op = draw(st.sampled_from(["<=", "<"]))
                cu = draw(output_constant(hi, sampled, rhi))
                expected &= Fraction(hi) <= cu if op == "<=" else Fraction(hi) < cu
            if which in ("lower", "both"):
                lop = draw(st.sampled_from([">=", ">"]))
                cl = draw(output_constant(lo, sampled, rlo))
                expected &= Fraction(lo) >= cl if lop == ">=" else Fraction(lo) > cl
            if which == "both" and draw(st.booleans()):
                conjuncts.append(
                    Chain((num(cl), var(name), num(cu)), ({">=": "<=", ">": "<"}[lop], op))
                )
            else:
                if which in ("upper", "both"):
                    conjuncts.append(bound_spec(draw, name, op, cu))
                if which in ("lower", "both"):
                    conjuncts.append(bound_spec(draw, name, lop, cl))
        g = All(tuple(conjuncts)) if len(conjuncts) > 1 else conjuncts[0]
        props.append(
            (f"p{k}", a, g, "proved" if expected or box is None else "violated", box is None)
        )
    return policy, domain, region, props


def test_box_method_equals_exact_truth_and_z3() -> None:
    """Box-shaped properties: the box verdict equals the truth computed here from every
    leaf's extreme vertex; z3 gives the same verdict or (rarely) unknown."""
    tally: Counter[str] = Counter()

    @SETTINGS
    @given(continuous_box_cases(), st.integers(0, 2**32 - 1))
    def run(case, seed: int) -> None:
        policy, domain, region, props = case
        ps = loads_properties(policy, toml_file([p[:3] for p in props], domain))
        by_box = check(policy, ps, method="box")
        by_smt = check(policy, ps, method="smt")
        by_auto = check(policy, ps)
        rng = np.random.default_rng(seed)
        for (name, a, g, expected, vacuous), rb, rs, ra in zip(
            props, by_box, by_smt, by_auto, strict=True
        ):
            context = f"{render(a)} => {render(g)}: box {rb}, smt {rs}"
            assert rb.name == rs.name == ra.name == name
            assert rb.status == expected, context
            assert (ra.status, ra.method) == (rb.status, rb.method)
            assert rs.method != rb.method
            tally["n"] += 1
            tally[rs.status] += 1
            if rs.status == "unknown":
                assert rs.reason, context
            else:
                assert rs.status == expected, context
            if vacuous:
                assert rb.reason is not None and "vacuous" in rb.reason
            for r in (rb, rs):
                assert r.seconds >= 0
                if r.status == "violated":
                    assert_replays(policy, region, a, g, r)
                else:
                    assert r.counterexample is None
                assert_sampling_consistent(policy, region, a, g, r, rng)

    run()
    print(tally)
    assert tally["n"] > 100
    # z3 is unknown where a violation lies only within float rounding of a boundary: 0-17%
    # of these generated properties over five runs (one drawn tree can carry dozens of them,
    # so the share jumps between runs); a regression that made z3 mostly unknown would show.
    assert tally["unknown"] <= 0.25 * tally["n"], tally
    # both verdicts in fair share, so the check is not vacuous (seven runs: violated 18-42 %,
    # proved 53-77 %)
    assert tally["violated"] > 0.1 * tally["n"] and tally["proved"] > 0.1 * tally["n"], tally


def discrete_truth(policy: Policy, box: Box | None, g: Spec) -> bool:
    """The guarantee (depending on the leaf only) holds in every leaf some double of the
    box reaches; action = argmax, lowest index on ties, computed here."""
    if box is None:
        return True
    actions = policy.actions or ()
    for leaf, _, _ in float_leaf_boxes(policy, box):
        node = policy.nodes[leaf]
        assert isinstance(node, CategoricalLeaf)
        best = max(range(len(actions)), key=lambda k: (node.probs[k], -k))
        env = {prob_key(a): Fraction(p) for a, p in zip(actions, node.probs, strict=True)}
        if not truth(g, env, actions[best]):
            return False
    return True


@st.composite
def discrete_guarantees(draw: st.DrawFn, policy: Policy, box_shaped: bool) -> Spec:
    actions = list(policy.actions or ())
    probs = sorted({p for n in policy.nodes if isinstance(n, CategoricalLeaf) for p in n.probs})
    items: list[Spec] = []
    for _ in range(draw(st.integers(1, 2))):
        kind = draw(st.sampled_from(["is", "not", "any", "prob"]))
        a = draw(st.sampled_from(actions))
        if kind == "is":
            items.append(Act(a))
        elif kind == "not":
            items.append(Act(a, False))
        elif kind == "any":
            chosen = (
                draw(st.lists(st.sampled_from(actions), min_size=2, max_size=3, unique=True))
                if len(actions) > 1
                else [a, a]
            )
            items.append(Some(tuple(Act(b) for b in chosen)))
        else:
            c = Fraction(draw(st.sampled_from([*probs, 0.5, 0.3])))
            if draw(st.booleans()):
                c += draw(st.sampled_from([Fraction(1, 10**6), -Fraction(1, 10**6)]))
            op = draw(st.sampled_from(["<=", "<", ">=", ">"]))
            items.append(bound_spec(draw, prob_key(a), op, c))
    if not box_shaped:
        kind = draw(st.sampled_from(["neg", "or", "input", "sum"]))
        a = draw(st.sampled_from(actions))
        if kind == "neg":
            items = [Neg(items[0]), *items[1:]]
        elif kind == "or":
            items = [Some((items[0], Act(a, False)))]
        elif kind == "input":
            inp = draw(st.sampled_from(policy.inputs))
            c = Fraction(draw(st.floats(inp.low, inp.high)))
            items = [Some((Cmp(var(inp.name), "<=", num(c)), items[0]))]
        else:
            b = draw(st.sampled_from(actions))
            c = Fraction(draw(st.sampled_from([0.5, 0.75, 0.9, 1.0])))
            items = [
                Cmp(Lin(((prob_key(a), Fraction(1)), (prob_key(b), Fraction(1, 2)))), ">=", num(c))
            ]
    return All(tuple(items)) if len(items) > 1 else items[0]


def test_discrete_box_method_equals_exact_truth_and_z3() -> None:
    tally: Counter[str] = Counter()

    @SETTINGS
    @given(bounded_policies(discrete=True), st.data())
    def run(policy: Policy, data: st.DataObject) -> None:
        region = region_of(policy, None)
        a, box = data.draw(box_assumptions(policy, region, WIDE))
        g = data.draw(discrete_guarantees(policy, box_shaped=True))
        expected = "proved" if discrete_truth(policy, box, g) else "violated"
        ps = loads_properties(policy, toml_file([("d", a, g)]))
        (rb,) = check(policy, ps, method="box")
        (rs,) = check(policy, ps, method="smt")
        context = f"{render(a)} => {render(g)}: box {rb}, smt {rs}"
        assert rb.status == expected, context
        assert rs.status in (expected, "unknown"), context
        tally["n"] += 1
        tally[rs.status] += 1
        rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
        for r in (rb, rs):
            if r.status == "violated":
                assert_replays(policy, region, a, g, r)
            assert_sampling_consistent(policy, region, a, g, r, rng)

    run()
    print(tally)
    assert tally["unknown"] <= 0.1 * tally["n"], tally
    assert tally["violated"] > 0.1 * tally["n"] and tally["proved"] > 0.1 * tally["n"], tally


# ---------------------------------------------------------------------------- non-box


@st.composite
def linear_assumptions(
    draw: st.DrawFn, policy: Policy, region: Box, rng: np.random.Generator
) -> Spec:
    """Linear combinations of inputs, disjunctions and negations (not box-shaped)."""
    X = dense_samples(policy, region, rng, count=50)
    names = [inp.name for inp in policy.inputs]
    parts: list[Spec] = []
    for _ in range(draw(st.integers(1, 2))):
        chosen = draw(st.lists(st.sampled_from(names), min_size=1, max_size=3, unique=True))
        coefs = [Fraction(draw(st.sampled_from([1, -1, 2, 0.5, -0.25, 3]))) for _ in chosen]
        lin = Lin(tuple(zip(chosen, coefs, strict=True)))
        vals = sorted(
            sum(float(c) * X[:, names.index(n)] for n, c in zip(chosen, coefs, strict=True))
        )
        c = Fraction(vals[draw(st.integers(0, len(vals) - 1))])
        kind = draw(st.sampled_from(["le", "ge", "not", "or"]))
        if kind == "le":
            parts.append(Cmp(lin, "<=", num(c)))
        elif kind == "ge":
            parts.append(Cmp(lin, ">", num(c)))
        elif kind == "not":
            parts.append(Neg(Cmp(lin, "<", num(c))))
        else:
            inp = draw(st.sampled_from(policy.inputs))
            c2 = Fraction(draw(st.floats(inp.low, inp.high)))
            parts.append(Some((Cmp(lin, "<=", num(c)), Cmp(var(inp.name), ">=", num(c2)))))
    if len(chosen) == 1 and len(parts) == 1 and isinstance(parts[0], Cmp):
        parts.append(
            Cmp(Lin(((names[0], Fraction(1)), (names[-1], Fraction(1)))), "<=", num(100))
        )  # keep it non-box (and harmless)
    return All(tuple(parts)) if len(parts) > 1 else parts[0]


@st.composite
def continuous_guarantees(
    draw: st.DrawFn, policy: Policy, region: Box, rng: np.random.Generator
) -> tuple[Spec, bool]:
    """A non-box guarantee, and whether it puts a tanh_affine output inside a linear
    combination (which z3 cannot decide exactly)."""
    X = dense_samples(policy, region, rng, count=50)
    cols, _ = columns(policy, X)
    outs = [o.name for o in policy.outputs]
    tanh = {o.name for o in policy.outputs if o.transform.kind == "tanh_affine"}
    kind = draw(st.sampled_from(["mix", "mix", "sum", "or", "not"]))
    y = draw(st.sampled_from(outs))

    def near(values: np.ndarray) -> Fraction:
        base = float(
            draw(st.sampled_from([np.max(values), np.min(values), float(np.median(values))]))
        )
        step = draw(st.sampled_from([0, Fraction(1, 10**6), Fraction(1, 100)]))
        return Fraction(base) + draw(st.sampled_from([-1, 1])) * step

    if kind == "mix":
        inp = draw(st.sampled_from(policy.inputs)).name
        k = Fraction(draw(st.sampled_from([1, -1, 0.5, 2])))
        lin = Lin(((y, Fraction(1)), (inp, -k)))
        c = near(cols[y] - float(k) * cols[inp])
        op = draw(st.sampled_from(["<=", ">="]))
        return Cmp(lin, op, num(c)), y in tanh
    if kind == "sum" and len(outs) > 1:
        y2 = draw(st.sampled_from([o for o in outs if o != y]))
        c = near(cols[y] + cols[y2])
        return Cmp(Lin(((y, Fraction(1)), (y2, Fraction(1)))), "<=", num(c)), bool({y, y2} & tanh)
    y2 = draw(st.sampled_from(outs))
    c1, c2 = near(cols[y]), near(cols[y2])
    if kind == "not":
        return Neg(All((Cmp(var(y), ">", num(c1)), Cmp(var(y2), "<", num(c2))))), False
    return Some((Cmp(var(y), "<=", num(c1)), Cmp(var(y2), ">=", num(c2)))), False


def test_non_box_properties_by_z3_agree_with_dense_sampling() -> None:
    tally: Counter[str] = Counter()

    @SETTINGS
    @given(bounded_policies(discrete=False), st.data())
    def run(policy: Policy, data: st.DataObject) -> None:
        rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
        region = region_of(policy, None)
        a = data.draw(linear_assumptions(policy, region, rng))
        g, has_tanh_mix = data.draw(continuous_guarantees(policy, region, rng))
        ps = loads_properties(policy, toml_file([("n", a, g)]))
        with pytest.raises(PropertyError, match="box-shaped"):
            check(policy, ps, method="box")
        (r,) = check(policy, ps, method="smt")
        context = f"{render(a)} => {render(g)}: {r}"
        if has_tanh_mix:
            assert r.status == "unknown", context
            assert r.reason is not None and "tanh_affine" in r.reason, context
            return
        tally["n"] += 1
        tally[r.status] += 1
        if r.status == "violated":
            assert_replays(policy, region, a, g, r)
        elif r.status == "unknown":
            assert r.reason
        assert_sampling_consistent(policy, region, a, g, r, rng)

    run()
    print(tally)
    assert tally["unknown"] <= 0.15 * tally["n"], tally
    # both verdicts are drawn often enough to test (one run drew only 18% violated)
    assert tally["violated"] > 0.1 * tally["n"] and tally["proved"] > 0.05 * tally["n"], tally


def test_discrete_non_box_properties_agree_with_dense_sampling() -> None:
    tally: Counter[str] = Counter()

    @settings(SETTINGS, max_examples=80)
    @given(bounded_policies(discrete=True), st.data())
    def run(policy: Policy, data: st.DataObject) -> None:
        rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
        region = region_of(policy, None)
        if data.draw(st.booleans()):
            a = data.draw(linear_assumptions(policy, region, rng))
        else:
            a, _ = data.draw(box_assumptions(policy, region))
        g = data.draw(discrete_guarantees(policy, box_shaped=False))
        ps = loads_properties(policy, toml_file([("n", a, g)]))
        (r,) = check(policy, ps)
        tally["n"] += 1
        tally[r.status] += 1
        if r.status == "violated":
            assert_replays(policy, region, a, g, r)
        elif r.status == "unknown":
            assert r.reason
        assert_sampling_consistent(policy, region, a, g, r, rng)

    run()
    print(tally)
    # auto decides these by LP now, which leaves no unknown where z3 left some; the
    # generated mix was 20-49 % violated over five draws (seeds 1-3, the CI profile, one more)
    assert tally["unknown"] <= 0.1 * tally["n"], tally
    assert tally["violated"] > 0.1 * tally["n"] and tally["proved"] > 0.05 * tally["n"], tally


# ---------------------------------------------------------------------------- fixed cases


def ramp(transform: Transform | None = None) -> Policy:
    """y = 2·x0 - x1 on x0 <= 0.5, else the constant 4; x in [-1, 1]^2."""
    return Policy(
        "ramp",
        [Input("x0", low=-1.0, high=1.0), Input("x1", low=-1.0, high=1.0)],
        [Output("y", transform=transform or Transform())],
        [
            Split(0, "<=", 0.5, 1, 2),
            LinearLeaf([LinearOutput(0.0, (Term(0, 2.0), Term(1, -1.0)))]),
            ConstantLeaf([4.0]),
        ],
    )


def results(policy: Policy, text: str, method: str = "auto") -> tuple[PropertyResult, ...]:
    return check(policy, loads_properties(policy, text), method=method)  # type: ignore[arg-type]


def test_hand_computed_verdicts_and_boundaries() -> None:
    p = ramp()
    # max over x0 <= 0.5 is 2*0.5 + 1 = 2 (attained), and 4 on x0 > 0.5.
    cases = {
        "x0 <= 0.5 => y <= 2": ("x0 <= 0.5", "y <= 2", "proved"),
        "x0 <= 0.5 => y < 2": ("x0 <= 0.5", "y < 2", "violated"),
        # x0 = 0.5 - 2**-54, x1 = -1: (2·x0) + 1 = 2 - 2**-53 rounds (half to even) to 2.0
        "x0 < 0.5 => y < 2": ("x0 < 0.5", "y < 2", "violated"),
        "x0 < 0.4 => y < 1.8": ("x0 < 0.4", "y < 1.8", "proved"),
        "x0 <= 0.5 => y >= -3": ("x0 <= 0.5", "y >= -3", "proved"),
        "x0 <= 0.5 => y > -3": ("x0 <= 0.5", "y > -3", "violated"),
        "everywhere y <= 4": ("true", "y <= 4", "proved"),
        "everywhere y <= 3.999": ("true", "y <= 3.999", "violated"),
        "x0 >= 0.6 => y == 4": ("x0 >= 0.6", "y == 4", "proved"),
        "x0 >= 0.5 => y == 4": ("x0 >= 0.5", "y == 4", "violated"),
        # y - 3·x0 is -x0 - x1 <= 2 on x0 <= 0.5, and 4 - 3·x0 < 2.5 (x0 > 0.5) beyond
        "linear": ("x0 + x1 <= 0", "y - 3 * x0 <= 2.5", "proved"),
        "linear strict": ("x0 + x1 <= 0", "y - 3 * x0 < 2.5", "proved"),
        "linear violated": ("x0 + x1 <= 0", "y - 3 * x0 <= 2.49", "violated"),
    }
    text = "".join(
        f"[[property]]\nname = '{k}'\nassume = '{a}'\nguarantee = '{g}'\n"
        for k, (a, g, _) in cases.items()
    )
    for r in results(p, text):
        assert r.status == cases[r.name][2], r
        if r.status == "violated":
            x = r.counterexample
            assert x is not None
            y = float(evaluate(p, np.array(x))[0])
            assert eval_by_hand(r.name, x, y), r


def eval_by_hand(name: str, x: tuple[float, ...], y: float) -> bool:
    """True when x breaks the named property (written out by hand, exactly)."""
    x0, x1, yq = Fraction(x[0]), Fraction(x[1]), Fraction(y)
    return {
        "x0 <= 0.5 => y < 2": x0 <= Fraction(1, 2) and not yq < 2,
        "x0 < 0.5 => y < 2": x0 < Fraction(1, 2) and not yq < 2,
        "x0 <= 0.5 => y > -3": x0 <= Fraction(1, 2) and not yq > -3,
        "everywhere y <= 3.999": not yq <= Fraction("3.999"),
        "x0 >= 0.5 => y == 4": x0 >= Fraction(1, 2) and yq != 4,
        "linear violated": x0 + x1 <= 0 and not yq - 3 * x0 <= Fraction("2.49"),
    }[name]


def test_numbers_are_exact_decimals_not_doubles() -> None:
    """0.1 in a property is one tenth: the double 0.1 is above it."""
    p = Policy("c", [Input("x", low=0.0, high=1.0)], [Output("y")], [ConstantLeaf([0.1])])
    exact_double = dec(0.1)  # 0.1000000000000000055511151231257827021181583404541015625
    text = (
        "[[property]]\nname = 'tenth'\nguarantee = 'y <= 0.1'\n"
        f"[[property]]\nname = 'double'\nguarantee = 'y <= {exact_double}'\n"
        f"[[property]]\nname = 'eq double'\nguarantee = 'y == {exact_double}'\n"
        "[[property]]\nname = 'eq tenth'\nguarantee = 'y == 0.1'\n"
    )
    for method in ("box", "smt"):
        got = {r.name: r.status for r in results(p, text, method)}
        assert got == {
            "tenth": "violated",
            "double": "proved",
            "eq double": "proved",
            "eq tenth": "violated",
        }, method


def test_clip_output_in_a_combination() -> None:
    """y = clip(2·x0 - x1, -1, 1.5) on x0 <= 0.5, clip(4) = 1.5 beyond. In real arithmetic
    max(y - x0) = 1.25 (x0 = 0.25, x1 = -1); float rounding of the leaf sum may add an ulp."""
    p = ramp(Transform("clip", -1.0, 1.5))
    region = region_of(p, None)
    lin = Lin((("y", Fraction(1)), ("x0", Fraction(-1))))
    specs = {
        "slack": Cmp(lin, "<=", num(Fraction("1.2500001"))),
        "below": Cmp(lin, "<", num(Fraction(5, 4))),
        "tight": Cmp(lin, "<=", num(Fraction(5, 4))),
        "clipped": Cmp(Lin((("y", Fraction(1)), ("x1", Fraction(1)))), "<=", num(Fraction(5, 2))),
    }
    out = check(p, loads_properties(p, toml_file([(k, Bool(True), g) for k, g in specs.items()])))
    got = {r.name: r for r in out}
    assert got["slack"].status == "proved"
    # attained exactly at (0.25, -1): never proved; z3 may miss it (unknown, with a reason)
    assert got["below"].status in ("violated", "unknown")
    assert got["below"].status == "violated" or got["below"].reason
    assert got["clipped"].status == "proved"  # y + x1 <= 1.5 + 1 (x0 > 0.5: y = 1.5)
    rng = np.random.default_rng(3)
    for k, g in specs.items():
        r = got[k]
        if r.status == "violated":
            assert_replays(p, region, Bool(True), g, r)
        assert_sampling_consistent(p, region, Bool(True), g, r, rng)


def test_float_rounding_of_the_leaf_sum_is_accounted_for() -> None:
    """y = 0.1 + 0.2·x on [0, 1]: in real arithmetic (of these doubles) the max is
    0.1d + 0.2d = 0.30000000000000001665..., but the controller computes 0.1 + 0.2 =
    0.30000000000000004 at x = 1. A bound at the real max is violated by the float64
    controller: neither method may prove it."""
    p = Policy(
        "r",
        [Input("x", low=0.0, high=1.0)],
        [Output("y")],
        [LinearLeaf([LinearOutput(0.1, (Term(0, 0.2),))])],
    )
    real_max = Fraction(0.1) + Fraction(0.2)
    assert Fraction(float(evaluate(p, np.array([1.0]))[0])) > real_max
    text = (
        f"[[property]]\nname = 'box'\nguarantee = 'y <= {dec(real_max)}'\n"
        f"[[property]]\nname = 'mixed'\nguarantee = 'y + x <= {dec(real_max + 1)}'\n"
        f"[[property]]\nname = 'or'\nguarantee = 'y <= {dec(real_max)} or x < 1'\n"
    )
    for method in ("auto", "smt"):
        for r in results(p, text, method):
            assert r.status != "proved", (method, r)
            if r.status == "violated":
                assert r.counterexample == (1.0,)
    (r,) = results(
        p, text.split("[[property]]")[0] + "[[property]]" + text.split("[[property]]")[1], "box"
    )
    assert r.status == "violated"


def test_tanh_affine_inside_a_combination_is_unknown_with_the_reason() -> None:
    p = ramp(Transform("tanh_affine", -2.0, 2.0))
    text = (
        "[[property]]\nname = 'mixed'\nguarantee = 'y + x0 <= 10'\n"
        "[[property]]\nname = 'alone'\nguarantee = 'y <= 2'\n"
        "[[property]]\nname = 'alone in a disjunction'\n"
        "guarantee = 'y <= 1.93 or x0 > 0.5'\n"
        "[[property]]\nname = 'negated alone'\nguarantee = 'not y > 2'\n"
    )
    got = {r.name: r for r in results(p, text)}
    assert got["mixed"].status == "unknown"
    assert "tanh_affine" in (got["mixed"].reason or "")
    assert got["alone"].status == "proved"
    assert got["negated alone"].status == "proved"
    # On x0 <= 0.5, u = 2·x0 - x1 <= 2 and -2 + 2·(tanh(2) + 1) = 1.92806 < 1.93; beyond,
    # u = 4 but x0 > 0.5.
    assert got["alone in a disjunction"].status == "proved"
    text = "[[property]]\nname = 'tight'\nguarantee = 'y <= 1.928 or x0 > 0.5'\n"
    (r,) = results(p, text)
    assert r.status == "violated"
    assert r.counterexample is not None
    env, _, _ = env_of(p, r.counterexample)
    assert not (env["y"] <= Fraction("1.928") or env["x0"] > Fraction(1, 2))


TANH01 = Transform("tanh_affine", 0.0, 1.0)


def injective_points(t: Transform, start: float, count: int) -> list[float]:
    """Leaf values u where the deployed T is strictly increasing over u's float neighbours,
    so the smallest double with T(u) > T(prev(u)) is u itself (the exact inverse edge)."""
    out = []
    u = start
    while len(out) < count:
        u += 1e-3
        near = np.array([math.nextafter(u, -math.inf), u, math.nextafter(u, math.inf)])
        y = apply_transform(t, near)
        if y[0] < y[1] < y[2]:
            out.append(u)
    return out


@pytest.mark.parametrize(
    ("t", "c"),
    [
        *[(TANH01, c) for c in injective_points(TANH01, -0.7, 3)],
        (Transform("tanh_affine", -1.0, 2.0), 0.5),
        (Transform("tanh_affine", -1.0, 2.0), -2.0),
        (Transform("tanh_affine", -3.0, 3.0), 0.01),
    ],
)
def test_tanh_affine_bounds_are_exact_to_the_last_double(t: Transform, c: float) -> None:
    """A constant leaf u = c under tanh_affine: y = T(c) exactly (the reference's value).
    Bounds one double either side of T(c) are decided exactly by both methods (z3 via the
    inverse thresholds over the doubles), also inside a disjunction and a negation."""
    p = Policy(
        "t",
        [Input("x", low=0.0, high=1.0)],
        [Output("y", transform=t)],
        [Split(0, "<=", 0.5, 1, 2), ConstantLeaf([c]), ConstantLeaf([-5.0])],
    )
    y = float(apply_transform(t, np.array([c]))[0])
    assert float(evaluate(p, np.array([0.2]))[0]) == y
    below, above = math.nextafter(y, -math.inf), math.nextafter(y, math.inf)
    cases = {
        f"y <= {dec(y)}": "proved",
        f"y < {dec(y)}": "violated",
        f"y <= {dec(below)}": "violated",
        f"y < {dec(above)}": "proved",
        f"x > 0.5 or y > {dec(below)}": "proved",
        f"x > 0.5 or y > {dec(y)}": "violated",
        f"x > 0.5 or y <= {dec(below)}": "violated",
        f"not (y > {dec(y)} and x <= 0.5)": "proved",
        f"x > 0.5 or y >= {dec(y)}": "proved",
        f"x > 0.5 or y >= {dec(above)}": "violated",
        f"x > 0.5 or y == {dec(y)}": "proved",
        f"x > 0.5 or y == {dec(above)}": "violated",
    }
    text = "".join(f"[[property]]\nname = 'p{k}'\nguarantee = '{g}'\n" for k, g in enumerate(cases))
    for method in ("auto", "smt"):
        for (g, want), r in zip(cases.items(), results(p, text, method), strict=True):
            assert r.status == want, (method, g, r)
            if r.status == "violated":
                assert r.counterexample is not None and r.counterexample[0] <= 0.5
                assert r.outputs == (y,)


def test_vacuous_box_assumption_is_proved_with_a_reason() -> None:
    p = ramp()
    text = (
        "[[property]]\nname = 'empty'\nassume = 'x0 >= 0.7 and x0 <= 0.6'\n"
        "guarantee = 'y <= -100'\n"
        "[[property]]\nname = 'not a double'\nassume = 'x0 == 0.3'\n"
        "guarantee = 'y <= -100'\n"
        "[[property]]\nname = 'outside the domain'\nassume = 'x1 >= 5'\n"
        "guarantee = 'y <= -100'\n"
    )
    for r in results(p, text, "box"):
        assert r.status == "proved", r
        assert r.reason is not None and "vacuous" in r.reason, r


@pytest.mark.parametrize("method", ["auto", "smt"])
def test_vacuous_assumption_decided_by_z3_is_proved_with_a_reason(method: str) -> None:
    """A proof that holds only because no input meets the assumption must say so, whichever
    method decided it (PropertyResult.reason: 'a note (e.g. a vacuous proof)')."""
    p = ramp()
    text = "[[property]]\nname = 'empty sum'\nassume = 'x0 + x1 >= 2.5'\nguarantee = 'y <= -100'\n"
    if method == "smt":
        text += (
            "[[property]]\nname = 'empty box'\nassume = 'x0 >= 0.7 and x0 <= 0.6'\n"
            "guarantee = 'y <= -100'\n"
        )
    for r in results(p, text, method):
        assert r.status == "proved", r
        assert r.reason is not None and "vacuous" in r.reason, r


def test_domain_table_narrows_the_region() -> None:
    p = ramp()
    body = "[[property]]\nname = 'low'\nguarantee = 'y <= 2'\n"
    (wide,) = results(p, body)
    assert wide.status == "violated"
    assert wide.counterexample is not None and wide.counterexample[0] > 0.5
    (narrow,) = results(p, "[domain]\nx0 = [-1.0, 0.5]\n" + body)
    assert narrow.status == "proved"
    (smt,) = results(
        p, "[domain]\nx0 = [-1.0, 0.5]\n[[property]]\nname = 's'\nguarantee = 'y <= 2.001'\n", "smt"
    )
    assert smt.status == "proved"
    # a violation must be found inside the narrowed region
    (r,) = results(
        p, "[domain]\nx0 = [0.0, 0.4]\n[[property]]\nname = 'n'\nguarantee = 'y <= 1.7'\n"
    )
    assert r.status == "violated"
    assert r.counterexample is not None and 0.0 <= r.counterexample[0] <= 0.4
    with pytest.raises(PropertyError, match="x0"):
        results(p, "[domain]\nx0 = [2.0, 3.0]\n" + body)


def test_check_api() -> None:
    p = ramp()
    props = [
        Property("a", parse(p, "x0 <= 0", allow={"x"}), parse(p, "y <= 0.5")),
        Property("b", parse(p, "true", allow={"x"}), parse(p, "y <= 4")),
    ]
    seen: list[PropertyResult] = []
    out = check(p, props, on_result=seen.append)
    assert [r.name for r in out] == ["a", "b"] == [r.name for r in seen]
    assert [r.status for r in out] == ["violated", "proved"]
    with pytest.raises(PropertyError, match="method"):
        check(p, props, method="guess")  # type: ignore[arg-type]
    with pytest.raises(PropertyError, match="box-shaped"):
        check(
            p,
            [Property("c", parse(p, "x0 + x1 <= 0", allow={"x"}), parse(p, "y <= 1"))],
            method="box",
        )
    assert check(p, []) == ()


# ---------------------------------------------------------------------------- timeouts


def big_tree(depth: int = 10, n_in: int = 6, seed: int = 0) -> Policy:
    rng = np.random.default_rng(seed)
    nodes: list[object] = []
    splits = 2**depth - 1
    for i in range(2 * splits + 1):
        if i < splits:
            nodes.append(
                Split(
                    int(rng.integers(n_in)),
                    "<=" if rng.random() < 0.5 else "<",
                    float(rng.uniform(-1, 1)),
                    2 * i + 1,
                    2 * i + 2,
                )
            )
        else:
            nodes.append(
                LinearLeaf(
                    [
                        LinearOutput(
                            float(rng.uniform(-1, 1)),
                            tuple(
                                Term(int(f), float(rng.uniform(-2, 2)))
                                for f in rng.choice(n_in, 3, replace=False)
                            ),
                        )
                        for _ in range(2)
                    ]
                )
            )
    return Policy(
        "big",
        [Input(f"x{i}", low=-1.0, high=1.0) for i in range(n_in)],
        [Output("y0"), Output("y1", transform=Transform("clip", -1.0, 1.0))],
        nodes,
    )


@pytest.mark.parametrize(("depth", "timeout"), [(10, 0.001), (6, 0.02)])
def test_tiny_timeout_gives_unknown_or_a_correct_verdict(depth: int, timeout: float) -> None:
    """z3 needs far longer than the timeout on these trees (seconds on 64 leaves): the
    verdict is unknown with the reason, or else right."""
    p = big_tree(depth)
    rng = np.random.default_rng(1)
    region = region_of(p, None)
    X = dense_samples(p, region, rng, count=3000)
    cols, _ = columns(p, X)
    hi = float(np.max(cols["y0"] + cols["y1"] - cols["x0"]))
    a = Cmp(Lin((("x0", Fraction(1)), ("x1", Fraction(1)))), "<=", num(Fraction(1, 2)))
    lin = Lin((("y0", Fraction(1)), ("y1", Fraction(1)), ("x0", Fraction(-1))))
    specs = [
        ("above sampled max", a, Cmp(lin, "<=", num(hi + 1))),
        ("below sampled max", Bool(True), Cmp(lin, "<=", num(hi - 1))),
    ]
    ps = loads_properties(p, toml_file(specs, timeout=timeout))
    assert all(prop.timeout == timeout for prop in ps.properties)
    out = check(p, ps)
    for (_, a_, g), r in zip(specs, out, strict=True):
        assert r.status in ("proved", "violated", "unknown")
        if r.status == "unknown":
            assert r.reason and "timeout" in r.reason, r
        if r.status == "violated":
            assert_replays(p, region, a_, g, r)
        assert_sampling_consistent(p, region, a_, g, r, rng)
    assert out[1].status != "proved"


# ---------------------------------------------------------------------------- the example


def test_example_property_file() -> None:
    policy = load(EXAMPLES / "inverted_pendulum.json")
    text = (EXAMPLES / "inverted_pendulum.props.toml").read_text()
    ps = loads_properties(policy, text)
    out = check(policy, ps)
    statuses = [r.status for r in out]
    assert "proved" in statuses and "violated" in statuses, out
    # The file's [domain] narrows cart_velocity to [-5, 5]; the expressions written out
    # by hand (exact decimals), to replay each counterexample independently.
    h = Fraction

    def breaks(name: str, env: dict[str, Fraction]) -> bool:
        a, v, w, f = (
            env["pole_angle"],
            env["cart_velocity"],
            env["pole_angular_velocity"],
            env["force"],
        )
        assert -5 <= v <= 5 and -1 <= env["cart_position"] <= 1
        assert h(-0.2) <= a <= h(0.2) and -10 <= w <= 10  # the declared doubles
        return {
            "force within actuator limits": not (-3 <= f <= 3),
            "pushes right when the pole falls right": a >= h("0.1")
            and w >= h("0.5")
            and not f >= 1,
            "gentle near upright": h("-0.01") <= a <= h("0.01")
            and h("-0.1") <= w <= h("0.1")
            and not -1 <= f <= 1,
            "no push left when the tip moves right": a + h("0.1") * w >= h("0.05") and not f >= 0,
        }[name]

    for r in out:
        if r.status == "violated":
            assert r.counterexample is not None
            env, _, finite = env_of(policy, r.counterexample)
            assert finite and breaks(r.name, env), r
            assert r.leaf == leaf_index(policy, np.array(r.counterexample))
        elif r.status == "proved":
            rng = np.random.default_rng(0)
            X = dense_samples(
                policy, region_of(policy, {"cart_velocity": (-5.0, 5.0)}), rng, count=20000
            )
            for x in X[:: max(1, len(X) // 3000)]:
                env, _, _ = env_of(policy, x)
                assert not breaks(r.name, env), (r, x)


def test_discrete_example_by_hand() -> None:
    """examples/lane_change.json, with verdicts worked out from its tree by hand (node 8 is
    unreachable; probabilities are doubles, so prob >= 0.95 fails for the double 0.95)."""
    policy = load(EXAMPLES / "lane_change.json")
    h, gap, speed = var("headway"), var("left_gap"), var("speed")
    cases: list[tuple[str, Spec, Spec, str]] = [
        (
            "slow when boxed in",
            All((Cmp(h, "<=", num(15)), Cmp(gap, "<", num(20)))),
            Act("slow_down"),
            "proved",
        ),
        ("no change left when close", Cmp(h, "<=", num(15)), Act("change_left", False), "violated"),
        (
            "keeps lane when free",
            All((Cmp(h, ">", num(15)), Cmp(speed, "<=", num(35)))),
            All((Act("keep_lane"), Cmp(var(prob_key("keep_lane")), ">=", num(Fraction("0.9499"))))),
            "proved",
        ),
        (
            "0.95 is not the double 0.95",
            All((Cmp(h, ">", num(15)), Cmp(speed, "<=", num(35)))),
            Cmp(var(prob_key("keep_lane")), ">=", num(Fraction("0.95"))),
            "violated",
        ),
        (
            "fast traffic",
            All((Cmp(speed, ">", num(35)), Cmp(h, ">", num(15)))),
            Some((Act("slow_down"), Act("keep_lane"))),
            "proved",
        ),
        (
            "sum",
            Cmp(Lin((("headway", Fraction(1)), ("left_gap", Fraction(1)))), "<=", num(30)),
            Act("keep_lane", False),
            "violated",
        ),
        (
            "not far",
            Neg(Cmp(h, ">", num(15))),
            Cmp(var(prob_key("change_left")), "<=", num(Fraction("0.9"))),
            "violated",
        ),
        (
            "not far (double)",
            Neg(Cmp(h, ">", num(15))),
            Cmp(var(prob_key("change_left")), "<=", num(0.9)),
            "proved",
        ),
        (
            "no gap",
            Cmp(gap, "<=", num(0)),
            Some((Act("slow_down"), Act("change_left"), Cmp(h, ">", num(15)))),
            "proved",
        ),
        (
            "style",
            Cmp(var("driver_style"), ">", num(0)),
            Some((Act("change_left"), Cmp(h, ">", num(15)), Cmp(gap, "<", num(20)))),
            "proved",
        ),
    ]
    region = region_of(policy, None)
    ps = loads_properties(policy, toml_file([(n, a, g) for n, a, g, _ in cases]))
    rng = np.random.default_rng(5)
    for method in ("auto", "smt"):
        for (name, a, g, want), r in zip(cases, check(policy, ps, method=method), strict=True):
            assert r.name == name
            assert r.status == want, (method, r)
            if r.status == "violated":
                assert_replays(policy, region, a, g, r)
            assert_sampling_consistent(policy, region, a, g, r, rng)


def test_unbounded_domains() -> None:
    """Leaf boxes handle an unbounded domain exactly (an overflowing output breaks the
    guarantee that mentions it); z3 cannot bound the rounding there and says so."""
    p = Policy(
        "u",
        [Input("x0"), Input("x1")],
        [Output("y"), Output("z")],
        [LinearLeaf([LinearOutput(0.0, (Term(0, 10.0), Term(1, -10.0))), LinearOutput(1.0, ())])],
    )
    text = (
        "[[property]]\nname = 'overflow'\nguarantee = 'y <= 1e400'\n"
        "[[property]]\nname = 'other output'\nguarantee = 'z <= 1'\n"
        "[[property]]\nname = 'boxed'\nassume = '-1 <= x0 <= 1 and -1 <= x1 <= 1'\n"
        "guarantee = 'y <= 20'\n"
        "[[property]]\nname = 'mixed'\nguarantee = 'y - x0 <= 1'\n"
    )
    got = {r.name: r for r in results(p, text)}
    assert got["overflow"].status == "violated"
    x = got["overflow"].counterexample
    assert x is not None and not math.isfinite(float(evaluate(p, np.array(x))[0]))
    assert got["other output"].status == "proved"
    assert got["boxed"].status == "proved"
    assert got["mixed"].status == "unknown"
    assert "bound" in (got["mixed"].reason or "")
    # with a [domain] the same property is decided
    (r,) = results(
        p,
        "[domain]\nx0 = [-1.0, 1.0]\nx1 = [-1.0, 1.0]\n"
        "[[property]]\nname = 'mixed'\nguarantee = 'y - x0 <= 1'\n",
    )
    assert r.status == "violated"
    env, _, _ = env_of(p, r.counterexample or ())
    assert env["y"] - env["x0"] > 1
