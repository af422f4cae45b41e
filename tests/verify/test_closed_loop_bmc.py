"""Closed-loop BMC and interval propagation against exhaustive float64 simulation."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from icct.ir import Input, LinearLeaf, LinearOutput, Output, Policy, Split, Term, Transform, load
from verify.closed_loop import (
    bmc,
    check_closed_loop,
    first_violation,
    intervals,
    parse_init,
    parse_safe,
    reach,
)
from verify.plants import Plant, load_plant

NAMES = ("p", "v")


def _case(seed: int) -> tuple[Policy, Plant, tuple[np.ndarray, np.ndarray]]:
    """A 2-leaf linear-leaf policy on a random stable-ish 2-state plant."""
    rng = np.random.default_rng(seed)
    kind = ("identity", "clip")[seed % 2]
    transform = Transform(kind, -1.0, 1.0) if kind == "clip" else Transform()
    leaves = [
        LinearLeaf(
            (
                LinearOutput(
                    round(float(rng.uniform(-0.2, 0.2)), 3),
                    (
                        Term(0, round(float(rng.uniform(-0.8, 0.0)), 3)),
                        Term(1, round(float(rng.uniform(-0.8, 0.0)), 3)),
                    ),
                ),
            )
        )
        for _ in range(2)
    ]
    policy = Policy(
        name="rand",
        inputs=tuple(Input(n, low=-10.0, high=10.0) for n in NAMES),
        outputs=(Output("u", transform=transform),),
        nodes=(Split(0, "<=", round(float(rng.uniform(-0.3, 0.3)), 3), 1, 2), *leaves),
    )
    A = np.array([[1.0, 0.1], [round(float(rng.uniform(-0.3, 0.3)), 2), 0.9]])
    B = np.array([[0.0], [0.5]])
    plant = Plant(NAMES, A, B, np.zeros(2), np.eye(2), np.zeros(2), ("u",), NAMES, 0.1)
    lo = np.array([-0.5, -0.5])
    return policy, plant, (lo, lo + 1.0)


def _grid(init: tuple[np.ndarray, np.ndarray], k: int) -> list[np.ndarray]:
    return [
        np.array(x)
        for x in itertools.product(*(np.linspace(a, b, k) for a, b in zip(*init, strict=True)))
    ]


def _replays(policy: Policy, plant: Plant, safe: object, traj: np.ndarray) -> None:
    again = plant.simulate(policy, traj[0], len(traj) - 1)
    np.testing.assert_array_equal(again, traj)
    found = first_violation(policy, plant, safe, again)  # type: ignore[arg-type]
    assert found is not None and found[0] == len(traj) - 1


def test_bmc_agrees_with_dense_simulation() -> None:
    horizon, verdicts = 3, []
    for seed in range(8):
        policy, plant, init = _case(seed)
        sims = [plant.simulate(policy, x0, horizon) for x0 in _grid(init, 11)]
        peaks = [np.abs(s[:, 0]).max() for s in sims]
        # even seeds: half the grid violates; odd seeds: 5 % above every simulated peak
        bound = round(float(np.median(peaks) if seed % 2 == 0 else 1.05 * max(peaks)), 3)
        safe = parse_safe(plant, f"-{bound} <= p <= {bound}")
        unsafe_sim = any(first_violation(policy, plant, safe, s) for s in sims)
        r = bmc(policy, plant, init, safe, horizon, timeout=10, prune=seed % 4 < 2)
        verdicts.append(r.status)
        if unsafe_sim:
            assert r.status != "safe", seed
        if r.status == "unsafe":
            assert r.trajectory is not None
            _replays(policy, plant, safe, r.trajectory)
    assert "unsafe" in verdicts and "safe" in verdicts, verdicts


def test_bmc_proves_a_safe_case_and_margin_matters() -> None:
    policy, plant, init = _case(1)
    safe = parse_safe(plant, "-100 <= p <= 100")
    assert bmc(policy, plant, init, safe, 4, timeout=10).status == "safe"
    # the initial box itself violates at step 0
    tight = parse_safe(plant, "p <= 0.4")
    r = bmc(policy, plant, init, tight, 4, timeout=10)
    assert r.status == "unsafe" and r.step == 0 and r.trajectory is not None
    assert r.trajectory[0][0] > 0.4


def test_observation_outside_the_domain_is_a_violation() -> None:
    policy, plant, init = _case(0)
    narrow = policy.replace(
        inputs=(Input("p", low=-0.6, high=0.6), Input("v", low=-10.0, high=10.0))
    )
    r = bmc(narrow, plant, (init[0], init[1] + 0.5), parse_safe(plant, "true"), 2, timeout=10)
    assert r.status == "unsafe" and "domain" in (r.reason or "")
    assert r.trajectory is not None and abs(r.trajectory[-1][0]) > 0.6


def test_intervals_contain_every_simulated_trajectory() -> None:
    rng = np.random.default_rng(5)
    for seed in range(6):
        policy, plant, init = _case(seed)
        boxes, why = reach(policy, plant, init, 15)
        assert why is None
        starts = _grid(init, 5) + list(rng.uniform(*init, (50, 2)))
        for x0 in starts:
            xs = plant.simulate(policy, x0, 15)
            for (lo, hi), x in zip(boxes, xs, strict=True):
                assert (lo <= x).all() and (x <= hi).all()


def test_intervals_verdicts_are_sound() -> None:
    policy, plant, init = _case(2)
    assert intervals(policy, plant, init, parse_safe(plant, "-50 <= p <= 50"), 10).status == "safe"
    r = intervals(policy, plant, init, parse_safe(plant, "p <= 0.45"), 10)
    assert r.status == "unsafe" and r.trajectory is not None
    _replays(policy, plant, parse_safe(plant, "p <= 0.45"), r.trajectory)


@pytest.fixture(scope="module")
def pendulum() -> tuple[Policy, Plant]:
    return load("examples/inverted_pendulum.json"), load_plant("examples/cartpole_plant.toml")


def test_pendulum_tanh_bmc_is_a_proof_and_intervals_contain(pendulum) -> None:
    policy, plant = pendulum
    init = parse_init(
        plant,
        "cart_position=-0.05:0.05,pole_angle=-0.02:0.02,"
        "cart_velocity=-0.05:0.05,pole_angular_velocity=-0.05:0.05",
    )
    safe = "-0.2 <= pole_angle <= 0.2"
    r = bmc(policy, plant, init, parse_safe(plant, safe), 1, timeout=20, prune=False)
    assert r.status == "safe" and "tanh_affine enclosed" in r.method
    bound = plant.bind(policy)
    boxes, _ = reach(policy, plant, init, 10)
    for x0 in _grid(init, 3):
        xs = bound.simulate(policy, x0, len(boxes) - 1)
        for (lo, hi), x in zip(boxes, xs, strict=True):
            assert (lo <= x).all() and (x <= hi).all()
    falls = check_closed_loop(policy, plant, init, "-0.01 <= pole_angle <= 0.01", 10)
    assert falls.status == "unsafe" and falls.trajectory is not None
    _replays(policy, bound, parse_safe(plant, "-0.01 <= pole_angle <= 0.01"), falls.trajectory)
