"""verify.lp (rigorous LP bounds) against exact vertex enumeration, and verify.lp_properties
(``method="lp"``) against z3, the exact box method, an independent per-leaf LP and dense
sampling."""

from __future__ import annotations

from collections import Counter
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from icct.ir import Input, LinearLeaf, LinearOutput, Output, Policy, Split, Term, Transform
from icct.ir import load as load_policy
from tests.support.lp_helpers import exact_bound, exact_max
from tests.support.property_helpers import (
    All,
    Cmp,
    Lin,
    dense_samples,
    num,
    render,
    var,
    violations,
)
from tests.verify.test_verify_check import (
    EXAMPLES,
    assert_replays,
    assert_sampling_consistent,
    bounded_policies,
    continuous_box_cases,
    continuous_guarantees,
    linear_assumptions,
    region_of,
    toml_file,
)
from verify import check, loads_properties
from verify.check import LP_METHOD
from verify.lp import LP, maximize, maximize_directions, slack_lp, upper_bound

SETTINGS = settings(
    max_examples=80,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)

# ---------------------------------------------------------------------------- verify.lp

NUMBERS = st.one_of(
    st.floats(-10, 10, allow_nan=False, allow_subnormal=False),
    st.sampled_from([0.0, 1.0, -1.0, 0.1, 1e-9, 3.0000000000000004, 1e8]),
)
# HiGHS drops matrix entries below 1e-9 and scales badly across 1e17: bounds stay rigorous
# there (tested with NUMBERS) but are tight only on well-scaled data.
TAME = st.one_of(
    st.just(0.0),
    st.floats(0.01, 10),
    st.floats(-10, -0.01),
    st.sampled_from([1.0, -1.0, 0.1, 3.0000000000000004]),
)


@st.composite
def small_lps(draw: st.DrawFn, numbers: st.SearchStrategy[float] = NUMBERS) -> LP:
    n = draw(st.integers(1, 3))
    m = draw(st.integers(0, 4))
    G = np.array([[draw(numbers) for _ in range(n)] for _ in range(m)]).reshape(m, n)
    h = np.array([draw(numbers) for _ in range(m)])
    c = np.array([draw(numbers) for _ in range(n)])
    lo = np.array([draw(st.floats(-5, 0, allow_nan=False)) for _ in range(n)])
    hi = lo + np.array([draw(st.floats(0, 5, allow_nan=False)) for _ in range(n)])
    return LP(c, G, h, lo, hi)


@SETTINGS
@given(small_lps(), st.data())
def test_bound_is_rigorous_for_any_multipliers(lp: LP, data: st.DataObject) -> None:
    """For any y >= 0, upper_bound >= the exact value of the bound formula >= the optimum."""
    y = np.array([data.draw(st.floats(0, 10, allow_nan=False)) for _ in lp.h])
    best = exact_max(lp.c, lp.G, lp.h, lp.lo, lp.hi)
    formula = exact_bound(lp.c, lp.G, lp.h, lp.lo, lp.hi, y)
    b = upper_bound(lp, y)
    assert Fraction(b) >= formula
    if best is not None:
        assert formula >= best


@SETTINGS
@given(st.lists(small_lps(TAME), min_size=1, max_size=6))
def test_solver_bounds_are_rigorous_and_tight(lps: list[LP]) -> None:
    """One block-diagonal HiGHS call: each bound is >= the exact optimum and, when the LP
    is feasible, within solver tolerance of it; the same as solving each LP alone."""
    together = maximize(lps)
    for lp, sol in zip(lps, together, strict=True):
        best = exact_max(lp.c, lp.G, lp.h, lp.lo, lp.hi)
        if best is None:
            continue  # infeasible: any bound is true
        assert Fraction(sol.bound) >= best
        scale = 1 + float(np.abs(lp.c) @ np.maximum(np.abs(lp.lo), np.abs(lp.hi)))
        assert sol.bound <= float(best) + 1e-6 * scale, (sol.bound, float(best))
        (alone,) = maximize([lp])
        assert abs(alone.bound - sol.bound) <= 1e-6 * scale


@st.composite
def polytopes_and_directions(
    draw: st.DrawFn,
) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """A polytope of 2-3 variables (a box cut by 0-6 rows, some repeated or redundant:
    degenerate vertices) and 8-20 directions, for the vertex path of maximize_directions."""
    n = draw(st.integers(2, 3))
    m = draw(st.integers(0, 6))
    G = np.array([[draw(TAME) for _ in range(n)] for _ in range(m)]).reshape(m, n)
    h = np.array([draw(st.floats(0.1, 5)) for _ in range(m)])
    if m and draw(st.booleans()):  # a row twice, and one only a little looser
        G = np.vstack([G, G[:1], G[:1]])
        h = np.concatenate([h, h[:1], h[:1] + 1e-3])
    lo = np.array([draw(st.floats(-3, -0.5)) for _ in range(n)])
    hi = np.array([draw(st.floats(0.5, 3)) for _ in range(n)])
    k = draw(st.integers(8, 20))
    C = np.array([[draw(TAME) for _ in range(n)] for _ in range(k)])
    return (G, h, lo, hi), C


@SETTINGS
@given(st.lists(polytopes_and_directions(), min_size=1, max_size=3))
def test_direction_bounds_are_rigorous_and_tight(
    items: list[tuple[tuple[np.ndarray, ...], np.ndarray]],
) -> None:
    """The vertex path (Qhull, batched square solves, least squares and nnls at degenerate
    vertices): every bound >= the exact optimum of its direction and within 1e-6 of it."""
    got = maximize_directions(items)  # type: ignore[arg-type]
    for ((G, h, lo, hi), C), bounds in zip(items, got, strict=True):
        assert bounds.shape == (len(C),)
        for c, b in zip(C, bounds, strict=True):
            best = exact_max(c, G, h, lo, hi)
            assert best is not None  # the origin is inside: h > 0, lo < 0 < hi
            assert Fraction(float(b)) >= best
            scale = 1 + float(np.abs(c) @ np.maximum(np.abs(lo), np.abs(hi)))
            assert float(b) <= float(best) + 1e-6 * scale, (b, float(best))


@SETTINGS
@given(st.one_of(small_lps(), small_lps(TAME)))
def test_slack_lp_proves_only_empty_polytopes(lp: LP) -> None:
    """Emptiness proofs are never wrong; on well-scaled data (HiGHS refuses right-hand sides
    beyond 1e20) every polytope that is empty by a margin gets one."""
    if not lp.G.shape[0] or not (np.abs(lp.G).max(axis=1) > 0).all():
        return
    s = slack_lp(lp.G, lp.h, lp.lo, lp.hi)
    assert s is not None
    (sol,) = maximize([s.lp])
    feasible = exact_max(np.zeros(len(lp.c)), lp.G, lp.h, lp.lo, lp.hi) is not None
    if sol.bound < 0:
        assert not feasible
    if not feasible:  # the solver finds the proof whenever the polytope is empty by a margin
        best = exact_max(s.lp.c, s.lp.G, s.lp.h, s.lp.lo, s.lp.hi)
        assert best is not None and best < 0
        tame = np.abs(s.lp.h).max() < 1e15 and np.abs(s.lp.lo).max() < 1e15
        if best < -1e-6 and tame:
            assert sol.bound < 0


def test_bound_overflow_is_no_claim() -> None:
    lp = LP(np.array([1e300]), np.zeros((0, 1)), np.zeros(0), np.array([-1e300]), np.array([1e300]))
    assert upper_bound(lp, np.zeros(0)) == float("inf")


# ---------------------------------------------------------------------------- properties


def test_lp_agrees_with_z3_and_dense_sampling() -> None:
    """Non-box linear properties on generated policies, many on purpose at a boundary: the
    LP verdict replays when violated, no sampled input breaks a proved one, and it equals
    z3's wherever z3 decides; LP is unknown only where z3 is too."""
    tally: Counter[str] = Counter()

    @SETTINGS
    @given(bounded_policies(discrete=False), st.data())
    def run(policy: Policy, data: st.DataObject) -> None:
        rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
        region = region_of(policy, None)
        a = data.draw(linear_assumptions(policy, region, rng))
        g, has_tanh_mix = data.draw(continuous_guarantees(policy, region, rng))
        ps = loads_properties(policy, toml_file([("n", a, g)]))
        (auto,) = check(policy, ps)
        if has_tanh_mix:
            assert auto.status == "unknown" and "tanh_affine" in (auto.reason or "")
            return
        (r,) = check(policy, ps, method="lp")
        (rs,) = check(policy, ps, method="smt")
        assert (auto.status, auto.method) == (r.status, r.method)
        context = f"{render(a)} => {render(g)}: lp {r}, smt {rs}"
        tally["n"] += 1
        tally[r.status] += 1
        if r.status == "violated":
            assert_replays(policy, region, a, g, r)
        if "unknown" not in (r.status, rs.status):
            assert r.status == rs.status, context
        if r.status == "unknown":
            tally["lp unknown, z3 " + rs.status] += 1
        assert_sampling_consistent(policy, region, a, g, r, rng)

    run()
    print(tally)
    assert tally["lp unknown, z3 proved"] + tally["lp unknown, z3 violated"] == 0, tally
    # unknown only where a violation lies within the leaves' float rounding of a boundary
    # and no double replays it (the generator puts constants there on purpose): 0-8% of
    # the drawn properties over seven runs
    assert tally["unknown"] <= 0.12 * tally["n"], tally
    assert tally["violated"] > 0.1 * tally["n"] and tally["proved"] > 0.1 * tally["n"], tally


def test_lp_equals_the_exact_box_method_on_box_properties() -> None:
    """On box-shaped properties (boundaries included) the truth is known exactly from every
    leaf's extreme vertex; the LP verdict must equal it (and the box method's), never
    unknown, with the same vacuity."""
    tally: Counter[str] = Counter()

    @SETTINGS
    @given(continuous_box_cases())
    def run(case: tuple) -> None:
        policy, domain, region, props = case
        ps = loads_properties(policy, toml_file([p[:3] for p in props], domain))
        by_box = check(policy, ps, method="box")
        by_lp = check(policy, ps, method="lp")
        for (_, a, g, expected, vacuous), rb, rl in zip(props, by_box, by_lp, strict=True):
            context = f"{render(a)} => {render(g)}: box {rb}, lp {rl}"
            assert rl.status == rb.status == expected, context
            assert rl.vacuous == rb.vacuous == vacuous, context
            tally[rl.status] += 1
            if rl.status == "violated":
                assert_replays(policy, region, a, g, rl)

    run()
    print(tally)
    assert tally["violated"] > 20 and tally["proved"] > 20, tally


def dense_tree(depth: int, n: int = 6, seed: int = 0, transform: Transform | None = None) -> Policy:
    """A complete tree of the given depth, dense linear leaves over n inputs in [-1, 1]."""
    rng = np.random.default_rng(seed)
    nodes: list[object] = [
        Split(
            int(rng.integers(n)),
            "<=",
            round(float(rng.uniform(-0.8, 0.8)), 3),
            2 * i + 1,
            2 * i + 2,
        )
        for i in range(2**depth - 1)
    ]
    nodes += [
        LinearLeaf(
            (
                LinearOutput(
                    round(float(rng.uniform(-1, 1)), 3),
                    tuple(Term(f, round(float(rng.uniform(-2, 2)), 3)) for f in range(n)),
                ),
            )
        )
        for _ in range(2**depth)
    ]
    return Policy(
        name="dense",
        inputs=tuple(Input(f"x{i}", low=-1.0, high=1.0) for i in range(n)),
        outputs=(Output("y0", transform=transform or Transform()),),
        nodes=tuple(nodes),
    )  # type: ignore[arg-type]


def oracle(policy: Policy, s: float, t: float) -> float:
    """max y0 over x0 + x1 <= s, x2 - x3 >= t by a plain per-leaf linprog (no rigour)."""
    from icct.ir import leaf_boxes

    best = -np.inf
    n = len(policy.inputs)
    A = np.zeros((2, n))
    A[0, 0] = A[0, 1] = 1.0
    A[1, 2], A[1, 3] = -1.0, 1.0
    for leaf, box in leaf_boxes(policy).items():
        node = policy.nodes[leaf]
        assert isinstance(node, LinearLeaf)
        c = np.zeros(n)
        for term in node.outputs[0].terms:
            c[term.feature] = term.coef
        bounds = [iv.float_bounds() for iv in box]
        res = linprog(-c, A_ub=A, b_ub=[s, -t], bounds=bounds, method="highs")
        if res.status == 0:
            best = max(best, -res.fun + node.outputs[0].bias)
    return best


@pytest.mark.parametrize("transform", [Transform(), Transform("clip", -2.0, 2.5)])
def test_dense_tree_non_box_property_matches_an_independent_lp(transform: Transform) -> None:
    """The issue's case: a 64-leaf dense-linear tree, a non-box assumption; z3 needs far
    longer. Every threshold of the guarantee is decided (no unknown), and the verdict is
    the one a plain per-leaf linprog gives when the margin is clear of its tolerance."""
    policy = dense_tree(6, transform=transform)
    s, t = 0.3, -0.2
    top = oracle(policy.replace(outputs=(Output("y0"),)), s, t)
    for c in np.linspace(top - 3, top + 1, 9):
        c = round(float(c), 4)
        expected = (
            "violated"
            if min(max(top, -2.0), 2.5) > c + 1e-6
            else "proved"
            if transform.kind == "identity" and top < c - 1e-6
            else None
        )
        if transform.kind == "clip":
            clipped = min(max(top, -2.0), 2.5)
            expected = (
                "violated" if clipped > c + 1e-6 else "proved" if clipped < c - 1e-6 else None
            )
        ps = loads_properties(
            policy,
            toml_file(
                [
                    (
                        "p",
                        All(
                            (
                                Cmp(
                                    Lin((("x0", Fraction(1)), ("x1", Fraction(1)))),
                                    "<=",
                                    num(Fraction(s)),
                                ),
                                Cmp(
                                    Lin((("x2", Fraction(1)), ("x3", Fraction(-1)))),
                                    ">=",
                                    num(Fraction(t)),
                                ),
                            )
                        ),
                        Cmp(var("y0"), "<=", num(Fraction(c))),
                    )
                ]
            ),
        )
        (r,) = check(policy, ps)
        assert r.method == LP_METHOD and r.status != "unknown", r
        if expected is not None:
            assert r.status == expected, (c, top, r)
        if r.status == "violated":
            x = np.array(r.counterexample)
            assert x[0] + x[1] <= s and x[2] - x[3] >= t


def test_shipped_example_properties_by_lp_agree_with_z3() -> None:
    policy = load_policy(EXAMPLES / "inverted_pendulum.json")
    from verify import load_properties

    ps = load_properties(policy, EXAMPLES / "inverted_pendulum.props.toml")
    by_lp = check(policy, ps, method="lp")
    by_smt = check(policy, ps, method="smt")
    assert [r.status for r in by_lp] == [r.status for r in by_smt]
    assert all(r.method == LP_METHOD for r in by_lp)


def _ramp(right: LinearLeaf) -> Policy:
    return Policy(
        name="ramp",
        inputs=(Input("a", low=0.0, high=1.0), Input("b", low=-1.0, high=1.0)),
        outputs=(Output("y"),),
        nodes=(Split(0, "<=", 0.5, 1, 2), LinearLeaf((LinearOutput(0.0, (Term(0, 2.0),)),)), right),
    )


@pytest.mark.parametrize(
    ("right", "assume", "guarantee", "status"),
    [
        # y = 2a on a <= 0.5; beyond: y = 1 + b (linear) or y = 2 (constant)
        ("linear", "a + b <= 3", "y <= 2", "proved"),  # max exactly 2 at the vertex (1, 1)
        ("linear", "a + b <= 3", "y < 2", "violated"),
        ("constant", "a + b >= 2", "y < 2", "violated"),  # the assumption is the point (1, 1)
        ("constant", "a + b >= 2", "y <= 2", "proved"),
        ("constant", "a + b > 2", "y <= 0", "proved"),  # vacuous
        ("constant", "a - b >= 1.5 and a <= 0.5", "y < 1", "violated"),
    ],
)
def test_knife_edges_are_decided_exactly(
    right: str, assume: str, guarantee: str, status: str
) -> None:
    """Bounds exactly at an attained extreme: the vertex or exact-rational stage decides."""
    leaf = (
        LinearLeaf((LinearOutput(1.0, (Term(1, 1.0),)),))
        if right == "linear"
        else LinearLeaf((LinearOutput(2.0, ()),))
    )
    policy = _ramp(leaf)
    ps = loads_properties(
        policy, f'[[property]]\nname = "k"\nassume = "{assume}"\nguarantee = "{guarantee}"\n'
    )
    (r,) = check(policy, ps, method="lp")
    assert r.status == status, r


def test_vacuous_linear_assumption_is_marked() -> None:
    policy = dense_tree(3, n=4)
    ps = loads_properties(
        policy, '[[property]]\nname = "v"\nassume = "x0 + x1 >= 2.5"\nguarantee = "y0 <= -100"\n'
    )
    (r,) = check(policy, ps, method="lp")
    assert r.status == "proved" and r.vacuous and "vacuous" in (r.reason or "")
    ps = loads_properties(
        policy, '[[property]]\nname = "v"\nassume = "x0 + x1 >= 1.5"\nguarantee = "y0 <= 100"\n'
    )
    (r,) = check(policy, ps, method="lp")
    assert r.status == "proved" and not r.vacuous


def test_proved_results_hold_on_dense_samples_of_a_big_tree() -> None:
    policy = dense_tree(8, n=6, seed=3)
    region = region_of(policy, None)
    rng = np.random.default_rng(1)
    X = dense_samples(policy, region, rng, count=20000)
    assume = All(
        (
            Cmp(Lin((("x0", Fraction(1)), ("x1", Fraction(1)))), "<=", num(0)),
            Cmp(Lin((("x2", Fraction(1)), ("x3", Fraction(-1)))), ">=", num(0)),
        )
    )
    for c in (Fraction(5), Fraction(6), Fraction(7), Fraction(8)):
        g = Cmp(var("y0"), "<=", num(c))
        (r,) = check(policy, loads_properties(policy, toml_file([("p", assume, g)])))
        assert r.status in ("proved", "violated")
        if r.status == "proved":
            assert not len(violations(policy, X, assume, g))
        else:
            assert_replays(policy, region, assume, g, r)


def test_z3_retry_slack_follows_the_numbers_that_matter(monkeypatch: pytest.MonkeyPatch) -> None:
    """A tree without a declared domain: when z3's first model does not survive rounding,
    the second search asks for slack relative to the model and the property's numbers
    (about 1e-9 here), not to the region's largest bound (DBL_MAX · 1e-9, which no input
    can meet: the answer was unknown for clear violations)."""
    import verify.smt_properties as sp
    from icct.ir import ConstantLeaf

    policy = Policy(
        name="s",
        inputs=(Input("x"),),
        outputs=(Output("y"),),
        nodes=(Split(0, "<=", 0.1, 1, 2), ConstantLeaf((5.0,)), ConstantLeaf((-5.0,))),
    )
    ps = loads_properties(
        policy, '[[property]]\nname = "n"\nassume = "x <= 0.1 and x >= 0"\nguarantee = "y <= 0"\n'
    )
    calls: list[Fraction] = []
    real = sp.find_violation

    def first_model_on_the_boundary(*args, margin=Fraction(0), **kwargs):  # type: ignore[no-untyped-def]
        calls.append(margin)
        if margin == 0 and args[3] is not None and len(calls) == 1:
            return "sat", [float(Fraction(1, 10)) * (1 + 2**-52)], None  # above 1/10
        return real(*args, margin=margin, **kwargs)

    monkeypatch.setattr(sp, "find_violation", first_model_on_the_boundary)
    (r,) = check(policy, ps, method="smt")
    assert r.status == "violated", r
    assert 0 < calls[1] < Fraction(1, 10**6), calls
