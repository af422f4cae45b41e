"""The demonstration data every PNT dataset produces: people, their decisions, the schema.

A person is one demonstrator with a hidden strategy; their decisions are in time order. A
decision has a ``context`` (features common to every action, the state of a pointwise
dataset) and, for pairwise (counterfactual) datasets, one feature row per action
(``options``), from which eq. 6.4-6.5 build the pairwise inputs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

Bounds = tuple[float | None, float | None]


@dataclass(frozen=True)
class Person:
    """One demonstrator: ``context`` (T, c), ``actions`` (T,), ``options`` (T, A, k) or None;
    ``strategy`` describes the hidden type (for reports only, never for learning)."""

    context: np.ndarray
    actions: np.ndarray
    options: np.ndarray | None = None
    strategy: dict[str, Any] = field(default_factory=dict)

    @property
    def decisions(self) -> int:
        return len(self.actions)

    def subset(self, rows: slice) -> Person:
        """The same person restricted to some decisions (e.g. the later ones)."""
        options = None if self.options is None else self.options[rows]
        return Person(self.context[rows], self.actions[rows], options, self.strategy)


@dataclass(frozen=True)
class Dataset:
    """Training and held-out demonstrators plus the feature and action schema."""

    name: str
    context_names: tuple[str, ...]
    context_bounds: tuple[Bounds, ...]
    action_names: tuple[str, ...]
    train: tuple[Person, ...]
    test: tuple[Person, ...]
    option_names: tuple[str, ...] = ()
    option_bounds: tuple[Bounds, ...] = ()
    description: str = ""

    @property
    def pairwise(self) -> bool:
        """True when decisions are learned by counterfactual pairwise comparison."""
        return bool(self.option_names)

    @property
    def n_actions(self) -> int:
        return len(self.action_names)

    def flat_states(self, person: Person) -> np.ndarray:
        """(T, c + A·k): the whole decision state as one vector, for pointwise baselines."""
        if person.options is None:
            return person.context
        return np.concatenate(
            [person.context, person.options.reshape(person.decisions, -1)], axis=1
        )
