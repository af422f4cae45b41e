"""The synthetic low-dimensional environment (chapter 6.3, item 1).

Each demonstrator (one "schedule" of 20 decisions) has a hidden type λ ∈ {1, 2}. A decision
sees z ~ N(0, 1) and x ∈ {0, 1} with P(x = 1) = 0.9 and answers
``y = x · 1[(z >= 0 and λ = 1) or (z < 0 and λ = 2)]``. The type is not in the state, so a
model without a person embedding cannot beat about 55 % (10 % of decisions have x = 0 and
are always 0; the others are a coin flip without λ).
"""

from __future__ import annotations

import numpy as np

from .base import Dataset, Person

STEPS = 20


def label(z: np.ndarray, x: np.ndarray, kind: int) -> np.ndarray:
    """The demonstrator's answer y for type ``kind`` (1 or 2)."""
    side = (z >= 0) if kind == 1 else (z < 0)
    return (x * side).astype(np.int64)


def _person(rng: np.random.Generator, steps: int) -> Person:
    kind = int(rng.integers(1, 3))
    z = rng.standard_normal(steps)
    x = (rng.random(steps) < 0.9).astype(np.float64)
    return Person(np.stack([z, x], axis=1), label(z, x, kind), strategy={"lambda": kind})


def make_lowdim(seed: int, n_train: int = 50, n_test: int = 50, steps: int = STEPS) -> Dataset:
    """``n_train`` training and ``n_test`` held-out demonstrators of ``steps`` decisions;
    the dissertation uses 50 and 50 (plus 10 for validation, unused here)."""
    rng = np.random.default_rng([seed, 6_3_1])
    people = [_person(rng, steps) for _ in range(n_train + n_test)]
    return Dataset(
        "lowdim",
        ("z", "x"),
        ((None, None), (0.0, 1.0)),
        ("y0", "y1"),
        tuple(people[:n_train]),
        tuple(people[n_train:]),
        description="synthetic low-dimensional environment (chapter 6.3)",
    )
