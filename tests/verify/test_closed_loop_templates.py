"""Template directions that follow the leaf modes, and the pruning of redundant rows, each
against what it claims: the mode's polygon maps onto itself, a dropped row is redundant
(an independent LP over what is kept), a pruned piece has the same vertices."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog
from scipy.spatial import HalfspaceIntersection

from icct.ir import Input, LinearLeaf, LinearOutput, Output, Policy, Split
from verify.closed_loop.pieces import Piece, prune_rows
from verify.closed_loop.templates import (
    MODE_LEAVES,
    ReachTemplate,
    directions,
    mode_directions,
    reach_template,
)
from verify.lp import VERTEX_DIM
from verify.plants import Plant

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def one_mode(M: np.ndarray) -> tuple[Policy, Plant]:
    """A 2-leaf tree whose leaves output 0, on the plant x⁺ = M x: both modes are M."""
    zero = LinearLeaf((LinearOutput(0.0, ()),))
    n = len(M)
    names = tuple(f"x{i}" for i in range(n))
    policy = Policy(
        name="mode",
        inputs=tuple(Input(v, low=-10.0, high=10.0) for v in names),
        outputs=(Output("u"),),
        nodes=(Split(0, "<=", 0.0, 1, 2), zero, zero),
    )
    plant = Plant(names, M, np.ones((n, 1)), np.zeros(n), np.eye(n), np.zeros(n), ("u",), names)
    return policy, plant


def contains_direction(rows: np.ndarray, d: np.ndarray) -> bool:
    """Some row is a positive multiple of d (to 1e-9)."""
    unit = rows / np.linalg.norm(rows, axis=1, keepdims=True)
    return bool((unit @ (d / np.linalg.norm(d)) > 1 - 1e-9).any())


@SETTINGS
@given(
    st.sampled_from([4, 6, 8, 12]),
    st.integers(1, 11),
    st.lists(st.floats(-3, 3), min_size=4, max_size=4),
    st.floats(0.5, 1.0),
)
def test_a_rotating_modes_polygon_maps_onto_itself(
    polygon: int, turn: int, entries: list[float], radius: float
) -> None:
    """M = S R S⁻¹ turns by a multiple of the polygon's angle: every direction d has dM
    (the support of M·X in d is that of X in dM) in the polygon again, so a hull in these
    directions does not grow as the mode turns the set."""
    S = np.array(entries).reshape(2, 2) + 4 * np.eye(2)
    angle = 2 * math.pi * (turn % polygon) / polygon
    if abs(math.sin(angle)) < 1e-6:
        return  # a real (±1) rotation: no complex pair
    R = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    M = radius * S @ R @ np.linalg.inv(S)
    per_leaf = mode_directions(*one_mode(M), polygon=polygon)
    assert sorted(per_leaf) == [1, 2]  # both leaves, the same mode
    rows = per_leaf[1]
    assert len(rows) == polygon
    np.testing.assert_array_equal(per_leaf[2], rows)
    for d in rows:
        assert contains_direction(rows, d @ M)


@SETTINGS
@given(
    st.lists(st.floats(-2, 2), min_size=9, max_size=9),
    st.lists(st.floats(0.1, 0.95), min_size=3, max_size=3, unique=True),
)
def test_a_real_modes_directions_are_its_left_eigenvectors(
    entries: list[float], eigenvalues: list[float]
) -> None:
    S = np.array(entries).reshape(3, 3) + 5 * np.eye(3)
    M = S @ np.diag(eigenvalues) @ np.linalg.inv(S)
    rows = mode_directions(*one_mode(M))[1]
    assert len(rows) == 2 * 3  # ± each eigenvector
    for d in rows:
        dM = d @ M
        assert np.linalg.norm(dM - (dM @ d) / (d @ d) * d) <= 1e-9 * np.linalg.norm(dM)
        assert contains_direction(rows, -d)


def test_the_reach_template_starts_with_the_box_and_takes_the_pieces_leaves() -> None:
    """hull() reads the box from the first 2n rows: ±eᵢ, then the octagon, then the modes
    of the leaves the pieces came through (none for pieces fresh from a merge)."""
    M = np.array([[0.9, 0.2], [-0.2, 0.9]])
    template = reach_template(*one_mode(M))
    base = directions(2)
    np.testing.assert_array_equal(template.rows([None, None]), base)
    rows = template.rows([1, None, 1])
    np.testing.assert_array_equal(rows[: len(base)], base)
    np.testing.assert_array_equal(rows[len(base) :], template.modes[1])
    both = template.rows([2, 1, 2])
    np.testing.assert_array_equal(
        both[len(base) :], np.vstack([template.modes[2], template.modes[1]])
    )


def test_a_merge_takes_the_modes_of_at_most_a_few_leaves() -> None:
    template = ReachTemplate(
        directions(2), {leaf: np.full((3, 2), float(leaf)) for leaf in range(20)}
    )
    rows = template.rows([*range(20), 5, 5, 7])
    chosen = rows[len(directions(2)) :: 3, 0].tolist()
    assert len(chosen) == MODE_LEAVES == 8
    assert chosen == [5.0, 7.0, 0.0, 1.0, 2.0, 3.0, 4.0, 6.0]  # the most used first, then by id


@st.composite
def cut_boxes(draw: st.DrawFn) -> Piece:
    """A box in 2-4 dimensions cut by a few facets and many redundant rows (loosened
    copies, rows far outside, rows the box alone satisfies)."""
    n = draw(st.integers(2, 4))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    facets = rng.normal(size=(draw(st.integers(1, 6)), n))
    g = np.abs(rng.normal(size=len(facets))) * 0.5 + 0.1
    loose = facets[rng.integers(len(facets), size=10)] * rng.uniform(0.5, 2, (10, 1))
    loose_g = (g[rng.integers(len(facets), size=10)] + rng.uniform(0.01, 1, 10)) * 3
    boxed = rng.normal(size=(5, n))
    boxed_g = np.abs(boxed).sum(axis=1) + 0.5  # |x| <= 1 already satisfies these
    G = np.vstack([facets, loose, boxed])
    h = np.concatenate([g, loose_g, boxed_g])
    order = rng.permutation(len(G))
    lo, hi = -np.ones(n), np.ones(n)
    return Piece(G[order], h[order], lo, hi, np.eye(n), np.zeros(n), np.zeros(n), 0)


def vertex_set(p: Piece) -> np.ndarray:
    n = len(p.lo)
    A = np.vstack([p.G, np.eye(n), -np.eye(n)])
    b = np.concatenate([p.g, p.hi, -p.lo])
    res = linprog(
        np.append(np.zeros(n), -1.0),
        A_ub=np.column_stack([A, np.linalg.norm(A, axis=1)]),
        b_ub=b,
        bounds=[(None, None)] * n + [(0, None)],
    )
    V = HalfspaceIntersection(np.column_stack([A, -b]), res.x[:n]).intersections
    return np.unique(np.round(V, 9), axis=0)


@SETTINGS
@given(cut_boxes())
def test_pruning_drops_only_redundant_rows(piece: Piece) -> None:
    (pruned,) = prune_rows([piece], 0)
    kept = {(*r, v) for r, v in zip(pruned.G, pruned.g, strict=True)}
    every = [(*r, v) for r, v in zip(piece.G, piece.g, strict=True)]
    assert kept <= set(every)  # rows are only dropped, never changed
    assert len(pruned.G) < len(piece.G)  # the redundant copies go
    n = len(piece.lo)
    for row, rhs in zip(piece.G, piece.g, strict=True):
        if (*row, rhs) in kept:
            continue
        res = linprog(
            -row, A_ub=pruned.G, b_ub=pruned.g, bounds=list(zip(piece.lo, piece.hi, strict=True))
        )
        assert res.status == 0 and -res.fun <= rhs + 1e-7 * (1 + abs(rhs)), (row, rhs, -res.fun)
    np.testing.assert_allclose(vertex_set(pruned), vertex_set(piece), atol=1e-8)
    assert pruned.G.shape[1] == n


def test_pieces_with_few_rows_are_left_alone() -> None:
    piece = Piece(
        np.array([[1.0, 1.0], [2.0, 2.0]]),
        np.array([1.0, 5.0]),
        -np.ones(2),
        np.ones(2),
        np.eye(2),
        np.zeros(2),
        np.zeros(2),
        0,
    )
    assert prune_rows([piece], 2)[0] is piece
    assert len(prune_rows([piece], 1)[0].G) == 1


def test_plants_beyond_the_vertex_dimension_keep_the_lp_path() -> None:
    """Above lp.VERTEX_DIM states Qhull's cost explodes and every support is an LP: no row
    pruning, no mode directions (a 10-state loop took minutes with them, 29 s without)."""
    n = VERTEX_DIM + 1
    rng = np.random.default_rng(0)
    G = rng.normal(size=(40, n))
    piece = Piece(
        G, np.full(40, 5.0), -np.ones(n), np.ones(n), np.eye(n), np.zeros(n), np.zeros(n), 0
    )
    assert prune_rows([piece], 0)[0] is piece
    M = 0.9 * np.eye(n)
    M[0, 1], M[1, 0] = 0.3, -0.3
    template = reach_template(*one_mode(M))
    assert template.modes == {}
    assert len(reach_template(*one_mode(M[:2, :2])).modes) == 2
