"""The synthetic scheduling environment (chapter 6.3, item 2; XD[ST-SR-TA]).

Two agents complete 20 tasks on a 4×4 grid. A task has a cell, a duration (1-5), a
deadline (an upper-bound constraint) and may have wait constraints (task j may start only
``w`` after task i finished, i < j). An agent travels at one cell per time unit (Manhattan
distance) and no two agents work on tasks in the same cell at once (proximity). Time runs in
unit steps; whenever an agent is idle and some task is available (not started, its waits
met, its deadline still reachable after travel and work, its cell free) the demonstrator
picks one by eq. 6.7:

    argmax_j  ρ1·H_EDF(j) + ρ2·H_dist(j) + H_ID(j, ρ3)

with H_EDF = −(deadline − now) in time units, H_dist = −travel/(MAX_TRAVEL + 1) and
H_ID = (ρ3·j + (1 − ρ3)·(−j))/(TASKS·(MAX_TRAVEL + 1)), and ρ1, ρ2, ρ3 ~ Bernoulli(1/2)
drawn independently per demonstrator; a demonstrator is one schedule. Decisions are
recorded with 14 features per task (the 13 of the notes plus "available", their
conjunction) and a context [agent, time, done].

Choices the chapter leaves open, and why:

- ρ1, ρ2 ∈ {0, 1}. The chapter says only "ρ1, ρ2 ∈ R drawn from a multivariate random
  distribution"; the reference generator draws its EDF and distance weights from {0, 1}.
  With continuous weights on terms of comparable scale the rule is an oblique, person-
  specific linear comparison of three pairwise features: a CART given every person's true ρ
  as input (150/100 schedules, seeds 0 and 1) reached only 52-53% at depth 6, 74-75% at
  depth 10 and at most 80% unbounded, so no depth-6 tree could reach the dissertation's
  96-99%. With the choices here the same oracle reaches 75-79%, 92% and 96-97%.
- The terms are scaled so each breaks the ties of the one before (a deadline differs by at
  least one time unit, a distance by at least 1/(MAX_TRAVEL + 1), an index term by less):
  the rule is lexicographic — earliest deadline first if ρ1, else nearest first if ρ2,
  then lowest or highest index by ρ3 — which axis-aligned splits on the pairwise
  differences can represent. The eight types (about six in effect, deadline ties being
  rare) keep every heuristic of eq. 6.7 active; the reference generator, despite computing
  the weighted score, picks the lowest or highest index among the candidates (ρ3 alone),
  which we do not copy.
"""

from __future__ import annotations

import numpy as np

from .base import Dataset, Person

TASKS, AGENTS, GRID, HORIZON = 20, 2, 4, 80
MAX_TRAVEL = 2 * (GRID - 1)
OPTION_NAMES = (
    "id",
    "agent_idle",
    "finished",
    "enabled",
    "alive",
    "travel_ok",
    "occupied",
    "distance",
    "orientation",
    "deadline",
    "in_progress",
    "orientation_x_distance",
    "tasks_in_cell",
    "available",
)
OPTION_BOUNDS = ((0.0, 1.0),) * 8 + (
    (-1.0, 1.0),
    (0.0, 1.0),
    (0.0, 1.0),
    (-1.0, 1.0),
    (0.0, 1.0),
    (0.0, 1.0),
)
CONTEXT_NAMES = ("agent", "time", "done")


def _score(rho: tuple[int, int, int], slack: np.ndarray, travel: np.ndarray) -> np.ndarray:
    j = np.arange(TASKS)
    h_edf = -slack
    h_dist = -travel / (MAX_TRAVEL + 1)
    h_id = (rho[2] * j + (1 - rho[2]) * (-j)) / (TASKS * (MAX_TRAVEL + 1))
    return rho[0] * h_edf + rho[1] * h_dist + h_id


def _schedule(rng: np.random.Generator) -> Person:
    rho = (int(rng.integers(0, 2)), int(rng.integers(0, 2)), int(rng.integers(0, 2)))
    cell = rng.integers(0, GRID, size=(TASKS, 2))
    duration = rng.integers(1, 6, size=TASKS)
    deadline = rng.integers(15, HORIZON, size=TASKS)
    waits = [
        (int(i), int(j), int(rng.integers(1, 6)))
        for i, j in (sorted(rng.choice(TASKS, 2, replace=False)) for _ in range(6))
    ]
    position = rng.integers(0, GRID, size=(AGENTS, 2))
    free_at = np.zeros(AGENTS, dtype=np.int64)
    working_cell = np.full((AGENTS, 2), -1)
    start = np.full(TASKS, -1)
    finish = np.full(TASKS, -1)
    per_cell = np.array([np.sum((cell == c).all(axis=1)) for c in cell]) / TASKS
    contexts, options, actions = [], [], []
    for now in range(HORIZON):
        for agent in range(AGENTS):
            if free_at[agent] > now:
                continue
            working_cell[agent] = -1
            started = start >= 0
            finished = started & (finish <= now)
            in_progress = started & ~finished
            enabled = np.ones(TASKS, dtype=bool)
            for i, j, w in waits:
                if not (finished[i] and finish[i] + w <= now):
                    enabled[j] = False
            travel = np.abs(cell - position[agent]).sum(axis=1)
            alive = deadline > now
            travel_ok = now + travel + duration <= deadline
            others = [working_cell[b] for b in range(AGENTS) if b != agent]
            occupied = np.array([any((c == o).all() for o in others) for c in cell])
            available = ~started & enabled & alive & travel_ok & ~occupied
            if not available.any():
                continue
            delta = cell - position[agent]
            orientation = np.arctan2(delta[:, 1], delta[:, 0]) / np.pi
            slack = (deadline - now).astype(np.float64)
            features = np.stack(
                [
                    np.arange(TASKS) / (TASKS - 1),
                    np.ones(TASKS),
                    finished,
                    enabled,
                    alive,
                    travel_ok,
                    occupied,
                    travel / MAX_TRAVEL,
                    orientation,
                    np.clip(slack, 0, None) / HORIZON,
                    in_progress,
                    orientation * travel / MAX_TRAVEL,
                    per_cell,
                    available,
                ],
                axis=1,
            )
            score = np.where(available, _score(rho, slack, travel), -np.inf)
            choice = int(np.argmax(score))
            contexts.append([agent, now / HORIZON, finished.mean()])
            options.append(features.astype(np.float64))
            actions.append(choice)
            start[choice] = now + travel[choice]
            finish[choice] = start[choice] + duration[choice]
            free_at[agent] = finish[choice]
            position[agent] = cell[choice]
            working_cell[agent] = cell[choice]
    return Person(
        np.array(contexts, dtype=np.float64),
        np.array(actions, dtype=np.int64),
        np.array(options),
        strategy={"rho": list(rho)},
    )


def make_scheduling(seed: int, n_train: int = 150, n_test: int = 100) -> Dataset:
    """``n_train`` training and ``n_test`` held-out schedules (one demonstrator each); the
    dissertation uses 150 and 100."""
    rng = np.random.default_rng([seed, 6_3_2])
    people: list[Person] = []
    while len(people) < n_train + n_test:
        person = _schedule(rng)
        if person.decisions >= 4:
            people.append(person)
    return Dataset(
        "scheduling",
        CONTEXT_NAMES,
        ((0.0, 1.0),) * 3,
        tuple(f"task{j}" for j in range(TASKS)),
        tuple(people[:n_train]),
        tuple(people[n_train:]),
        option_names=OPTION_NAMES,
        option_bounds=OPTION_BOUNDS,
        description="synthetic scheduling environment (chapter 6.3, eq. 6.7)",
    )
