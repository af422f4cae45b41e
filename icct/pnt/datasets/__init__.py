"""The PNT datasets of chapter 6.3, generated reproducibly from a seed."""

from __future__ import annotations

from collections.abc import Callable

from .base import Dataset, Person
from .lowdim import make_lowdim
from .scheduling import make_scheduling
from .taxi import make_taxi

MAKERS: dict[str, Callable[..., Dataset]] = {
    "lowdim": make_lowdim,
    "scheduling": make_scheduling,
    "taxi": make_taxi,
}


def make_dataset(name: str, seed: int, **sizes: int) -> Dataset:
    """The dataset ``name`` for ``seed``; ``sizes`` override its default sizes."""
    if name not in MAKERS:
        raise ValueError(f"unknown dataset {name!r}; choose from {', '.join(MAKERS)}")
    return MAKERS[name](seed, **sizes)


__all__ = [
    "MAKERS",
    "Dataset",
    "Person",
    "make_dataset",
    "make_lowdim",
    "make_scheduling",
    "make_taxi",
]
