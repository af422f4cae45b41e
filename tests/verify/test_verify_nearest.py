"""The near leaves found by the tree's boxes (``verify.nearest.Indexed``) against the whole
points × leaves matrix (``Dense``)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import verify.nearest
from icct.ir import IRError
from tests.support.strategies import probes
from tests.support.verify_helpers import continuous_policies
from verify.nearest import Dense, Indexed, hierarchy
from verify.regions import regions
from verify.robustness import _query, min_perturbation_batch


@settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data(), seed=st.integers(0, 2**32 - 1), few=st.sampled_from([0, 10**9]))
def test_indexed_finds_what_the_dense_matrix_holds(
    data: st.DataObject, seed: int, few: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The first nearest row of each point, and every pair within caps drawn around the
    distances (ties, infinities, -inf, and caps that grow and shrink between calls, which
    the kept pairs must answer), with the rows a random subset of the leaves."""
    monkeypatch.setattr(verify.nearest, "FEW", few)
    policy = data.draw(continuous_policies(max_depth=data.draw(st.integers(1, 6))))
    reg = regions(policy)
    rng = np.random.default_rng(seed)
    rows = np.flatnonzero(rng.random(len(reg)) < data.draw(st.sampled_from([0.3, 1.0])))
    if not len(rows):
        return
    scale = data.draw(st.sampled_from(["units", "domain"]))
    try:
        q = _query(policy, 0, (0.0, 1.0), None, scale)
    except ValueError:  # "domain" needs a bounded domain
        return
    if not q.movable.all():  # an input of zero width stays put: the dense search then
        return
    X = probes(policy, seed, count=6)
    X = X[np.isfinite(X).all(axis=1)][:9]
    if not len(X):
        return
    dense = Dense(reg, q, X, rows)
    indexed = Indexed(hierarchy(policy, reg, ("test", seed), rows), reg, q, X, rows)
    near, has = dense.nearest()
    got_near, got_has = indexed.nearest()
    assert np.array_equal(has, got_has)
    assert np.array_equal(near[has], got_near[has])
    d = dense.d
    for _ in range(3):
        pick = d[np.arange(len(X)), rng.integers(0, len(rows), len(X))]
        cap = np.where(
            rng.random(len(X)) < 0.15,
            rng.choice([np.inf, -np.inf, 0.0], len(X)),
            pick * rng.choice([1.0, 1.0 - 1e-16, 1.5, 0.5], len(X)),
        )
        p, k = indexed.within(cap)
        want_p, want_k = dense.within(cap)
        assert np.array_equal(p, want_p) and np.array_equal(k, want_k)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data(), seed=st.integers(0, 2**32 - 1))
def test_no_matrix_outgrows_a_chunk(
    data: st.DataObject, seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The batches are cut for the tree's boxes when those will be used; a matrix built
    anyway (fixed inputs, or a side with few feasible leaves) still holds at most a chunk's
    (point, leaf) pairs, or one point's."""
    import verify.robustness

    # the few-points search of the tree's boxes builds its matrix below a chunk too
    assert verify.nearest.FEW <= verify.robustness._CHUNK_ELEMENTS
    monkeypatch.setattr(verify.robustness, "_CHUNK_ELEMENTS", 64)
    monkeypatch.setattr(verify.nearest, "FEW", 64)
    rows_needed = data.draw(st.sampled_from([1, 2, 4, 8]))  # some sides below it
    monkeypatch.setattr(verify.robustness, "_INDEX_ROWS", rows_needed)
    monkeypatch.setattr(verify.robustness, "_INDEX_PAIRS", 1)
    sizes: list[tuple[int, int]] = []
    build = Dense.__init__

    def recorded(self: Dense, reg: object, q: object, X: np.ndarray, rows: np.ndarray) -> None:
        sizes.append((len(X), len(rows)))
        build(self, reg, q, X, rows)  # type: ignore[arg-type]

    monkeypatch.setattr(Dense, "__init__", recorded)
    policy = data.draw(continuous_policies(max_depth=data.draw(st.integers(2, 6))))
    X = probes(policy, seed, count=8)
    X = X[np.isfinite(X).all(axis=1)]
    features = None
    if data.draw(st.booleans()):
        features = [n for n in policy.input_names if data.draw(st.booleans())]
    try:
        min_perturbation_batch(policy, X, 0, (-0.5, 0.5), features=features)
    except IRError:  # NaN reachable
        return
    assert all(p * r <= 64 or p == 1 for p, r in sizes), sizes
