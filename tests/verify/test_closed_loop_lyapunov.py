"""Lyapunov certificates re-checked by eigenvalues; an unstable switching of stable modes."""

from __future__ import annotations

import numpy as np
import scipy.linalg

from icct.ir import Input, LinearLeaf, LinearOutput, Output, Policy, Split, Term, load
from verify.lyapunov import common_lyapunov, leaf_analysis, piecewise_lyapunov
from verify.modes import modes
from verify.plants import Plant, load_plant


def _switched(mats: list[np.ndarray]) -> tuple[Policy, Plant]:
    """x⁺ = u, u = M_q x with q the quadrant: M_0 in quadrants 1 and 3, M_1 in 2 and 4."""

    def leaf(M: np.ndarray) -> LinearLeaf:
        return LinearLeaf(
            tuple(
                LinearOutput(0.0, (Term(0, float(M[r, 0])), Term(1, float(M[r, 1]))))
                for r in (0, 1)
            )
        )

    a, b = mats
    policy = Policy(
        name="sw",
        inputs=(Input("x", low=-1.0, high=1.0), Input("y", low=-1.0, high=1.0)),
        outputs=(Output("ux"), Output("uy")),
        nodes=(
            Split(0, "<=", 0.0, 1, 4),
            Split(1, "<=", 0.0, 2, 3),
            leaf(a),
            leaf(b),
            Split(1, "<=", 0.0, 5, 6),
            leaf(b),
            leaf(a),
        ),
    )
    plant = Plant(
        ("x", "y"),
        np.zeros((2, 2)),
        np.eye(2),
        np.zeros(2),
        np.eye(2),
        np.zeros(2),
        ("ux", "uy"),
        ("x", "y"),
        0.05,
    )
    return policy, plant


def _unstable_pair() -> list[np.ndarray]:
    h = 0.05
    return [
        scipy.linalg.expm(h * np.array([[-0.1, 10.0], [-1.0, -0.1]])),
        scipy.linalg.expm(h * np.array([[-0.1, 1.0], [-10.0, -0.1]])),
    ]


def test_stable_pair_is_certified_and_rechecked() -> None:
    mats = [np.array([[0.5, 0.2], [0.0, 0.6]]), np.array([[0.6, 0.0], [0.2, 0.5]])]
    cert = common_lyapunov(mats)
    assert cert.status == "certified" and cert.P is not None
    P = cert.P[0]
    assert np.linalg.eigvalsh(P).min() > 0
    for M in mats:  # independent re-check: Mᵀ P M − P negative definite
        assert np.linalg.eigvalsh(M.T @ P @ M - P).max() < 0
    policy, plant = _switched(mats)
    pwq = piecewise_lyapunov(policy, plant)
    assert pwq.status == "certified" and pwq.P is not None and len(pwq.P) == 4


def test_unstable_switching_of_stable_modes_is_not_certified() -> None:
    mats = _unstable_pair()
    assert all(np.abs(np.linalg.eigvals(M)).max() < 1 for M in mats)  # each mode stable
    policy, plant = _switched(mats)
    xs = plant.simulate(policy, [0.01, 0.0], 100)
    assert np.abs(xs[-1]).max() > 10 * np.abs(xs[0]).max()  # the switched loop diverges
    assert {a.stable for a in leaf_analysis(policy, plant).leaves} == {True}
    assert common_lyapunov([m.M for m in modes(policy, plant)]).status == "not certified"
    assert piecewise_lyapunov(policy, plant).status == "not certified"


def test_leaf_analysis_of_the_car_following_example() -> None:
    policy, plant = (
        load("examples/car_following.json"),
        load_plant("examples/car_following_plant.toml"),
    )
    result = leaf_analysis(policy, plant)
    follow = next(a for a in result.leaves if a.leaf == 1)
    assert follow.stable and follow.inside
    np.testing.assert_allclose(follow.equilibrium, [10.0, 0.0], atol=1e-9)
    bound = plant.bind(policy)
    K = result.lqr_gain
    assert np.abs(np.linalg.eigvals(bound.A - bound.B @ K)).max() < 1


def test_offsets_shift_the_certificate_to_the_equilibrium() -> None:
    """The car-following loop rests at gap 10, not at the origin: the piecewise-quadratic
    certificate is built around that point, and re-checked here: each V_l is positive away
    from it and decreases along every mode's step between sampled region points."""
    policy, plant = (
        load("examples/car_following.json"),
        load_plant("examples/car_following_plant.toml"),
    )
    cert = piecewise_lyapunov(policy, plant)
    assert cert.status == "certified" and cert.P is not None, cert
    assert "x_e = (10, " in cert.proves
    x_e = np.array([10.0, 0.0])
    ms = modes(policy, plant)
    rng = np.random.default_rng(0)
    for i, m in enumerate(ms):
        X = rng.uniform(m.lo, m.hi, (400, 2))
        for x in X:
            z = np.append(x - x_e, 1.0)
            v = z @ cert.P[i] @ z
            assert v >= 0.99 * float((x - x_e) @ (x - x_e))
            nxt = m.M @ x + m.e
            j = next(
                (k for k, mm in enumerate(ms) if np.all(nxt >= mm.lo) and np.all(nxt <= mm.hi)),
                None,
            )
            if j is None:
                continue  # the step leaves the domain: nothing is claimed there
            z2 = np.append(nxt - x_e, 1.0)
            assert z2 @ cert.P[j] @ z2 <= v + 1e-9
    xs = plant.bind(policy).simulate(policy, [12.0, 0.5], 400)  # unsaturated start
    np.testing.assert_allclose(xs[-1], x_e, atol=1e-3)


def test_a_loop_without_a_rest_point_gets_the_reason() -> None:
    """The example cart-pole tree pushes with bias 0.05 at rest: no leaf mode holds its own
    equilibrium, so nothing can converge; the simulated cart indeed drifts away."""
    policy, plant = (
        load("examples/inverted_pendulum.json"),
        load_plant("examples/cartpole_plant.toml"),
    )
    cert = piecewise_lyapunov(policy, plant)
    assert cert.status == "not certified" and "rest point" in (cert.reason or "")
    xs = plant.bind(policy).simulate(policy, [0.0, 0.0, 0.0, 0.0], 300)
    assert np.abs(xs[-1, 0]) > 1.0
