"""Closed-loop polytopes and invariants against dense float64 simulation, z3 BMC and an
independent per-piece LP; generated piecewise-affine loops with both verdicts."""

from __future__ import annotations

import itertools
from collections import Counter
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from icct.ir import (
    Input,
    LinearLeaf,
    LinearOutput,
    Output,
    Policy,
    Split,
    Term,
    Transform,
    leaf_boxes,
    load,
)
from verify.closed_loop import (
    bmc,
    check_closed_loop,
    first_violation,
    parse_init,
    parse_safe,
)
from verify.closed_loop.common import Deadline
from verify.closed_loop.polytopes import polytopes
from verify.plants import Plant, PlantError, load_plant

SETTINGS = settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
NAMES = ("p", "v", "w")


@st.composite
def loops(
    draw: st.DrawFn, max_states: int = 3
) -> tuple[Policy, Plant, tuple[np.ndarray, np.ndarray]]:
    """A random tree (2-8 leaves, identity or clip) driving a random 2-3 state plant."""
    n = draw(st.integers(2, max_states))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    kind = draw(st.sampled_from(["identity", "clip"]))
    transform = Transform("clip", -1.0, 1.0) if kind == "clip" else Transform()
    depth = draw(st.integers(1, 3))
    nodes: list[object] = []

    def grow(d: int) -> int:
        me = len(nodes)
        if d == 0 or (d < depth and rng.random() < 0.3):
            nodes.append(
                LinearLeaf(
                    (
                        LinearOutput(
                            round(float(rng.uniform(-0.2, 0.2)), 3),
                            tuple(
                                Term(f, round(float(rng.uniform(-0.9, 0.1)), 3)) for f in range(n)
                            ),
                        ),
                    )
                )
            )
            return me
        nodes.append(None)
        t = round(float(rng.uniform(-0.3, 0.3)), 3)
        f = int(rng.integers(n))
        left = grow(d - 1)
        right = grow(d - 1)
        nodes[me] = Split(f, "<=", t, left, right)
        return me

    grow(depth)
    policy = Policy(
        name="loop",
        inputs=tuple(Input(NAMES[i], low=-10.0, high=10.0) for i in range(n)),
        outputs=(Output("u", transform=transform),),
        nodes=tuple(nodes),
    )  # type: ignore[arg-type]
    A = np.eye(n) + np.diag(np.full(n - 1, 0.1), 1)
    A[-1, 0] = round(float(rng.uniform(-0.3, 0.3)), 2)
    A[-1, -1] = 0.9
    B = np.zeros((n, 1))
    B[-1, 0] = 0.5
    plant = Plant(NAMES[:n], A, B, np.zeros(n), np.eye(n), np.zeros(n), ("u",), NAMES[:n], 0.1)
    lo = np.full(n, -0.5)
    return policy, plant, (lo, lo + 1.0)


def grid(init: tuple[np.ndarray, np.ndarray], k: int) -> np.ndarray:
    return np.array(
        list(itertools.product(*(np.linspace(a, b, k) for a, b in zip(*init, strict=True))))
    )


def replays(policy: Policy, plant: Plant, safe: object, traj: np.ndarray) -> None:
    """An unsafe trajectory is the float64 simulation from its first state, bit for bit,
    and violates exactly at its last step."""
    again = plant.simulate(policy, traj[0], len(traj))  # one more: the last observation
    np.testing.assert_array_equal(again[:-1], traj)
    found = first_violation(policy, plant, safe, again)  # type: ignore[arg-type]
    assert found is not None and found[0] == len(traj) - 1


def test_generated_loops_against_dense_simulation() -> None:
    """Safe bounds half-way between the simulated peak and 2x it, and below the peak: a
    simulated violation is never 'safe', an 'unsafe' trajectory replays, both verdicts
    occur and unknown is rare."""
    tally: Counter[str] = Counter()

    @SETTINGS
    @given(loops(), st.booleans())
    def run(case: tuple, above: bool) -> None:
        policy, plant, init = case
        horizon = 8
        starts = np.vstack(
            [
                grid(init, 7),
                np.random.default_rng(0).uniform(*init, (300, 2 if len(init[0]) == 2 else 3)),
            ]
        )
        trajs = plant.simulate_many(policy, starts, horizon)
        peak = float(np.abs(trajs[:, :, 0]).max())
        bound = Fraction(round(peak * (1.5 if above else 0.7), 4)).limit_denominator(10**4)
        safe = parse_safe(plant, f"-{float(bound)} <= p <= {float(bound)}")
        r = polytopes(policy, plant, init, safe, horizon, deadline=Deadline(20))
        tally[r.status] += 1
        simulated_bad = any(first_violation(policy, plant, safe, t) is not None for t in trajs)
        if simulated_bad:
            assert r.status != "safe"
        if r.status == "unsafe":
            assert r.trajectory is not None
            replays(policy, plant, safe, r.trajectory)

    run()
    print(tally)
    assert tally["safe"] >= 5 and tally["unsafe"] >= 5, tally
    assert tally["unknown"] <= 0.15 * sum(tally.values()), tally


def test_polytopes_agree_with_bmc_on_short_horizons() -> None:
    tally: Counter[str] = Counter()

    @settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(loops(max_states=2), st.booleans())
    def run(case: tuple, above: bool) -> None:
        policy, plant, init = case
        horizon = 3
        trajs = plant.simulate_many(policy, grid(init, 9), horizon)
        peak = float(np.abs(trajs[:, :, 0]).max())
        bound = round(peak * (1.2 if above else 0.8), 3)
        safe = parse_safe(plant, f"-{bound} <= p <= {bound}")
        rp = polytopes(policy, plant, init, safe, horizon, deadline=Deadline(20))
        rb = bmc(policy, plant, init, safe, horizon, timeout=20)
        tally[(rp.status, rb.status)] += 1
        if "unknown" not in (rp.status, rb.status):
            assert rp.status == rb.status, (rp, rb)

    run()
    print(tally)


def test_double_integrator_example_is_safe_for_30_steps_and_forever() -> None:
    policy, plant = (
        load("examples/car_following.json"),
        load_plant("examples/car_following_plant.toml"),
    )
    init = parse_init(plant, "gap=15:25,relative_speed=-2:2")
    safe = parse_safe(plant, "gap >= 5")
    r = check_closed_loop(policy, plant, init, safe, 30, timeout=30)
    assert r.status == "safe" and r.method.startswith("polytopes")
    assert [s.step for s in r.stats] == list(range(1, 31))
    forever = check_closed_loop(policy, plant, init, safe, None, timeout=30)
    assert forever.status == "safe" and forever.invariant is not None
    recheck_invariant(policy, plant.bind(policy), init, safe, forever.invariant)
    # a bound the loop does cross (the simulated minimum gap is about 9.62)
    tight = parse_safe(plant, "gap >= 9.7")
    r = check_closed_loop(policy, plant, init, tight, 80, timeout=30)
    assert r.status == "unsafe" and r.trajectory is not None
    replays(policy, plant.bind(policy), tight, r.trajectory)


def cartpole() -> tuple[Policy, Plant, tuple[np.ndarray, np.ndarray]]:
    """The shipped cart-pole example and the README's initial box."""
    plant = load_plant("examples/cartpole_plant.toml")
    init = parse_init(
        plant,
        "cart_position=-0.05:0.05,pole_angle=-0.02:0.02,"
        "cart_velocity=-0.05:0.05,pole_angular_velocity=-0.05:0.05",
    )
    return load("examples/inverted_pendulum.json"), plant, init


def test_cartpole_example_is_safe_for_100_steps() -> None:
    """The tanh_affine example whose set chatters across the tree's thresholds: proved for
    100 steps (merges in the modes' directions), with dense simulation in agreement; a
    bound the loop crosses is unsafe with a trajectory that replays."""
    policy, plant, init = cartpole()
    safe = parse_safe(plant, "-0.2 <= pole_angle <= 0.2")
    r = check_closed_loop(policy, plant, init, safe, 100, timeout=120)
    assert r.status == "safe", r.reason
    bound = plant.bind(policy)
    trajs = bound.simulate_many(policy, grid(init, 4), 100)
    assert not any(first_violation(policy, bound, safe, t) for t in trajs)
    tight = parse_safe(plant, "-0.1 <= pole_angle <= 0.1")  # simulated peak about 0.129
    r = check_closed_loop(policy, plant, init, tight, 100, timeout=60)
    assert r.status == "unsafe" and r.trajectory is not None
    replays(policy, bound, tight, r.trajectory)


def recheck_invariant(
    policy: Policy, plant: Plant, init: tuple[np.ndarray, np.ndarray], safe: object, inv: dict
) -> None:
    """X0 ⊆ S, S ⊆ safe, S inside the domain, and f(S ∩ leaf cell ∩ clip piece) ⊆ S, each by
    an independent float LP (scipy linprog) per piece, plus one-step simulation from many
    sampled states of S."""
    A, b = np.array(inv["A"]), np.array(inv["b"])
    for corner in itertools.product(*zip(*init, strict=True)):
        assert (A @ np.array(corner) <= b + 1e-12).all()
    scale = 1 + np.abs(b).max()
    n = plant.n
    bounds = [(None, None)] * n
    for r in range(n):  # observation in the domain (C = I here) and the state box
        for sign in (1, -1):
            c = np.zeros(n)
            c[r] = -sign
            res = linprog(c, A_ub=A, b_ub=b, bounds=bounds, method="highs")
            ext = -res.fun * sign
            inp = policy.inputs[r]
            assert inp.low - 1e-9 <= ext <= inp.high + 1e-9
    t = policy.outputs[0].transform
    for leaf, box in leaf_boxes(policy).items():
        node = policy.nodes[leaf]
        assert isinstance(node, LinearLeaf)
        out = node.outputs[0]
        K = np.zeros(n)
        for term in out.terms:
            K[term.feature] = term.coef
        cell = [iv.float_bounds() for iv in box]
        pieces = (
            [("mid", None)]
            if t.kind == "identity"
            else [("low", t.low), ("mid", None), ("high", t.high)]
        )
        for piece, value in pieces:
            rows, rhs = [A], [b]
            if piece == "low":
                rows.append(K[None]), rhs.append(np.array([t.low - out.bias]))
            elif piece == "high":
                rows.append(-K[None]), rhs.append(np.array([out.bias - t.high]))
            elif t.kind == "clip":
                rows += [K[None], -K[None]]
                rhs += [np.array([t.high - out.bias]), np.array([out.bias - t.low])]
            G, g = np.vstack(rows), np.concatenate(rhs)
            gain = np.zeros(n) if value is not None else K
            const = value if value is not None else out.bias
            M = plant.A + plant.B[:, :1] @ gain[None]
            e = plant.c + plant.B[:, 0] * const
            for i in range(len(A)):
                res = linprog(-(A[i] @ M), A_ub=G, b_ub=g, bounds=cell, method="highs")
                if res.status == 2:
                    continue  # this piece of S is empty
                assert res.status == 0
                assert -res.fun + A[i] @ e <= b[i] + 1e-7 * scale, (leaf, piece, i)
    rng = np.random.default_rng(0)
    lo = np.array([linprog(np.eye(n)[k], A_ub=A, b_ub=b, bounds=bounds).fun for k in range(n)])
    hi = np.array([-linprog(-np.eye(n)[k], A_ub=A, b_ub=b, bounds=bounds).fun for k in range(n)])
    X = rng.uniform(lo, hi, (20000, n))
    X = X[(b >= X @ A.T).all(axis=1)]
    assert len(X) > 1000
    nxt = plant.simulate_many(policy, X, 1)[:, 1]
    assert (nxt @ A.T <= b + 1e-9 * scale).all()
    assert all(first_violation(policy, plant, safe, x[None]) is None for x in X[:500])


def test_generated_invariants_recheck() -> None:
    """Whenever an invariant is found for a generated stable loop, it re-checks."""
    found = Counter[str]()

    @settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(loops(max_states=2))
    def run(case: tuple) -> None:
        policy, plant, init = case
        safe = parse_safe(plant, "-8 <= p <= 8 and -8 <= v <= 8")
        r = check_closed_loop(policy, plant, init, safe, None, timeout=20)
        found[r.status] += 1
        if r.status == "safe":
            recheck_invariant(policy, plant.bind(policy), init, safe, r.invariant)
        elif r.status == "unsafe":
            replays(policy, plant.bind(policy), safe, r.trajectory)

    run()
    print(found)
    assert found["safe"] >= 3, found


def test_a_loop_that_leaves_the_domain_is_unsafe_with_the_step() -> None:
    policy = Policy(
        name="push",
        inputs=(Input("p", low=-1.0, high=1.0), Input("v", low=-1.0, high=1.0)),
        outputs=(Output("u"),),
        nodes=(LinearLeaf((LinearOutput(0.5, ()),)),),
    )
    plant = Plant(
        ("p", "v"),
        np.array([[1.0, 0.1], [0.0, 1.0]]),
        np.array([[0.0], [0.1]]),
        np.zeros(2),
        np.eye(2),
        np.zeros(2),
        ("u",),
        ("p", "v"),
        0.1,
    )
    init = (np.array([-0.1, -0.1]), np.array([0.1, 0.1]))
    r = polytopes(policy, plant, init, parse_safe(plant, "-5 <= p <= 5"), 40, deadline=Deadline(20))
    assert r.status == "unsafe" and "domain" in (r.reason or "")
    replays(policy, plant, parse_safe(plant, "-5 <= p <= 5"), r.trajectory)


def test_the_timeout_bounds_the_whole_call() -> None:
    policy, plant, init = cartpole()
    d = Deadline(1.0)
    r = check_closed_loop(policy, plant, init, "-0.2 <= pole_angle <= 0.2", 100, timeout=1.0)
    assert d.elapsed() < 4.0
    assert r.status == "unknown" and "timeout" in (r.reason or "")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"horizon": None, "method": "bmc"}, "--horizon inf needs method polytopes"),
        ({"horizon": None, "safe": "gap >= 5"}, "unbounded"),
        ({"horizon": 10**9}, "between 0 and"),
    ],
)
def test_requests_that_cannot_be_answered_are_refused(kwargs: dict, message: str) -> None:
    policy = load("examples/car_following.json")
    plant = load_plant("examples/car_following_plant.toml")
    init = parse_init(plant, "gap=15:25,relative_speed=-2:2")
    args = {
        "safe": "gap >= 5 and gap <= 1000 and relative_speed <= 50 and relative_speed >= -50",
        "horizon": 10,
        "method": "auto",
    } | kwargs
    policy_bounded = policy.replace(
        inputs=(
            policy.inputs[0].__class__("gap", "m", None, None),
            policy.inputs[1].__class__("relative_speed", "m/s", None, None),
        )
    )
    with pytest.raises(PlantError, match=message):
        check_closed_loop(
            policy_bounded if "unbounded" in message else policy,
            plant,
            init,
            args["safe"],
            args["horizon"],
            method=args["method"],
            timeout=10,
        )
