"""A taxi-style domain with heterogeneous tree-policy demonstrators (chapter 6.3, item 3).

The dissertation's taxi data come from 70 user-drawn tree policies that are not public in a
reusable form, so demonstrators here are generated the same way: each person draws their
own depth-2 decision tree over the state [at_airport, at_village, at_city, wait, traffic]
(wait and traffic in 0..3; every node tests "at X" or "wait >= k" or "traffic >= k") with a
random action at each leaf, and acts by it, taking a uniformly random action with
probability ``noise`` (human inconsistency). A trajectory starts at a random location with
wait 0 and random traffic; "wait" raises the wait counter (to at most 3), driving moves the
taxi and resets it; traffic does a ±1 random walk. Each person gives 25 trajectories of
6 decisions, one after another.
"""

from __future__ import annotations

import numpy as np

from .base import Dataset, Person

ACTIONS = ("wait", "go_to_city", "go_to_village")
STATE_NAMES = ("at_airport", "at_village", "at_city", "wait", "traffic")
TESTS = [(0, 1), (1, 1), (2, 1), *((3, k) for k in (1, 2, 3)), *((4, k) for k in (1, 2, 3))]


def _tree(rng: np.random.Generator) -> tuple[list[tuple[int, int]], np.ndarray]:
    tests = [TESTS[int(i)] for i in rng.choice(len(TESTS), 3, replace=False)]
    while True:
        leaves = rng.integers(0, len(ACTIONS), size=4)
        if len(set(leaves.tolist())) > 1:
            return tests, leaves


def _act(tree: tuple[list[tuple[int, int]], np.ndarray], s: np.ndarray) -> int:
    tests, leaves = tree
    node = 0
    for _ in range(2):
        feature, k = tests[node]
        node = 2 * node + (1 if s[feature] >= k else 2)
    return int(leaves[node - 3])


def _person(rng: np.random.Generator, trajectories: int, steps: int, noise: float) -> Person:
    tree = _tree(rng)
    states, actions = [], []
    for _ in range(trajectories):
        s = np.zeros(5)
        s[int(rng.integers(0, 3))] = 1.0
        s[4] = float(rng.integers(0, 4))
        for _ in range(steps):
            a = int(rng.integers(0, 3)) if rng.random() < noise else _act(tree, s)
            states.append(s.copy())
            actions.append(a)
            if a == 0:
                s[3] = min(3.0, s[3] + 1)
            else:
                s[:3] = 0.0
                s[2 if a == 1 else 1] = 1.0
                s[3] = 0.0
            s[4] = float(np.clip(s[4] + rng.integers(-1, 2), 0, 3))
    return Person(
        np.array(states),
        np.array(actions, dtype=np.int64),
        strategy={"tests": [list(t) for t in tree[0]], "leaves": tree[1].tolist()},
    )


def make_taxi(
    seed: int,
    n_train: int = 50,
    n_test: int = 20,
    trajectories: int = 25,
    steps: int = 6,
    noise: float = 0.1,
) -> Dataset:
    """``n_train`` training and ``n_test`` held-out demonstrators (70 in all by default, as
    the dissertation's 70 tree policies)."""
    rng = np.random.default_rng([seed, 6_3_3])
    people = [_person(rng, trajectories, steps, noise) for _ in range(n_train + n_test)]
    bounds = ((0.0, 1.0),) * 3 + ((0.0, 3.0), (0.0, 3.0))
    return Dataset(
        "taxi",
        STATE_NAMES,
        bounds,
        ACTIONS,
        tuple(people[:n_train]),
        tuple(people[n_train:]),
        description="taxi domain with generated tree-policy demonstrators",
    )
