"""PNT on the synthetic low-dimensional environment: the data rule, learning the hidden type,
exact export of the discretized tree, and per-person specialization."""

from __future__ import annotations

import functools

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.tree import DecisionTreeClassifier

from icct.ir import Split, dumps, evaluate, loads
from icct.pnt import (
    PNT,
    PNTConfig,
    TrainedPNT,
    dataset_policy,
    evaluate_heldout,
    make_dataset,
    person_policy,
    split_person,
    to_policy,
    train_pnt,
)
from icct.pnt.adaptation import with_embedding
from icct.pnt.evaluation import infer_embeddings

torch.set_num_threads(1)


@functools.cache
def trained() -> tuple[TrainedPNT, object]:
    dataset = make_dataset("lowdim", 1, n_train=50, n_test=30)
    return train_pnt(dataset, PNTConfig(depth=4, epochs=60, seed=1)), dataset


def test_lowdim_labels_follow_the_rule_and_are_reproducible() -> None:
    a, b, c = (make_dataset("lowdim", s, n_train=40, n_test=10) for s in (3, 3, 4))
    for p, q in zip(a.train + a.test, b.train + b.test, strict=True):
        assert np.array_equal(p.context, q.context) and np.array_equal(p.actions, q.actions)
    assert not np.array_equal(a.train[0].context, c.train[0].context)
    xs = []
    for person in a.train + a.test:
        z, x = person.context[:, 0], person.context[:, 1]
        kind = person.strategy["lambda"]
        want = [
            int(xi == 1 and ((zi >= 0) if kind == 1 else (zi < 0)))
            for zi, xi in zip(z, x, strict=True)
        ]
        assert person.actions.tolist() == want and person.decisions == 20
        xs.append(x)
    assert 0.85 < np.concatenate(xs).mean() < 0.95
    assert {p.strategy["lambda"] for p in a.train} == {1, 2}


def test_pnt_beats_a_homogeneous_tree_by_a_wide_margin() -> None:
    model, dataset = trained()
    policy = dataset_policy(model.model, dataset)
    result = evaluate_heldout(model, dataset, policy)
    cart = DecisionTreeClassifier(max_depth=10, random_state=0).fit(
        np.concatenate([p.context for p in dataset.train]),
        np.concatenate([p.actions for p in dataset.train]),
    )
    later = [split_person(p)[1] for p in dataset.test]
    cart_acc = np.mean(np.concatenate([cart.predict(p.context) == p.actions for p in later]))
    assert result["scored_decisions"] == sum(p.decisions for p in later) == 300
    assert cart_acc < 0.65
    assert result["accuracy"] > 0.85
    assert result["accuracy_discretized"] > 0.85
    assert result["accuracy_ir"] == result["accuracy_discretized"]
    assert result["accuracy_discretized"] - cart_acc > 0.25


def test_inferred_embeddings_separate_the_hidden_types() -> None:
    model, dataset = trained()
    omegas = np.array([info["embedding"] for info in infer_embeddings(model, dataset)])
    kinds = np.array([p.strategy["lambda"] for p in dataset.test])
    best = 0.0
    for j in range(omegas.shape[1]):
        for t in np.unique(omegas[:, j]):
            guess = np.where(omegas[:, j] <= t, 1, 2)
            best = max(best, np.mean(guess == kinds), np.mean(guess != kinds))
    assert best >= 0.9


def _crisp_actions(model: PNT, x: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return model.discretized()(torch.tensor(x, dtype=model.beta.dtype)).argmax(1).numpy()


def _near_a_threshold(policy, row: np.ndarray) -> bool:
    return any(
        isinstance(n, Split)
        and abs(row[n.feature] - n.threshold) <= 1e-6 * max(1.0, abs(n.threshold))
        for n in policy.nodes
    )


def test_export_equals_the_discretized_torch_model_on_every_test_state() -> None:
    model, dataset = trained()
    policy = loads(dumps(dataset_policy(model.model, dataset)))
    rng = np.random.default_rng(0)
    inferred = infer_embeddings(model, dataset)
    own = [
        with_embedding(p.context, info["embedding"])
        for p, info in zip(dataset.test, inferred, strict=True)
    ]
    states = np.concatenate([p.context for p in dataset.test])
    anyone = np.concatenate([states, rng.random((len(states), 2))], axis=1)
    rows = np.concatenate([*own, anyone])
    ir = np.asarray(evaluate(policy, rows))
    torch_actions = _crisp_actions(model.model, rows)
    differ = np.nonzero(ir != torch_actions)[0]
    assert all(_near_a_threshold(policy, rows[i]) for i in differ)
    assert len(differ) <= 0.001 * len(rows)


def _random_pnt(seed: int, n_features: int, d: int, depth: int) -> PNT:
    torch.manual_seed(seed)
    model = PNT(n_features, 3, d, depth).double()
    with torch.no_grad():
        model.beta.copy_(
            torch.randint(-2, 3, model.beta.shape).double()
            * (2.0 ** torch.randint(-2, 3, model.beta.shape).double())
        )
        model.phi.copy_(torch.randn(model.phi.shape))
        model.alpha.fill_(float(np.random.default_rng(seed).choice([-1.5, 1.0, 2.0])))
        model.leaf_logits.copy_(torch.randn(model.leaf_logits.shape))
    return model


@settings(max_examples=30)
@given(st.integers(0, 10_000), st.integers(1, 3), st.integers(0, 2), st.integers(1, 4))
def test_export_is_exact_at_thresholds_and_everywhere_in_float64(
    seed: int, n_features: int, d: int, depth: int
) -> None:
    model = _random_pnt(seed, n_features, d, depth)
    policy = to_policy(
        model, [f"s{i}" for i in range(n_features)], [(None, None)] * n_features, ["a", "b", "c"]
    )
    rng = np.random.default_rng(seed)
    rows = rng.normal(size=(200, n_features + d))
    beta, phi = model.beta.detach().numpy(), model.phi.detach().numpy()
    picked = model.selected().numpy()
    for r, i in enumerate(rng.integers(0, model.n_nodes, size=100)):
        k = picked[i]
        if beta[i, k] != 0:
            rows[r, k] = phi[i, k] / beta[i, k]  # exact: beta is a small power-of-two multiple
    assert np.array_equal(np.asarray(evaluate(policy, rows)), _crisp_actions(model, rows))


@settings(max_examples=40)
@given(
    st.lists(st.floats(0.0, 1.0), min_size=2, max_size=2),
    st.lists(st.tuples(st.floats(-4, 4), st.sampled_from([0.0, 1.0])), min_size=1, max_size=30),
)
def test_specialized_tree_equals_the_full_tree_with_that_embedding(
    omega: list[float], states: list[tuple[float, float]]
) -> None:
    model, dataset = trained()
    policy = dataset_policy(model.model, dataset)
    mine = person_policy(policy, omega)
    assert [i.name for i in mine.inputs] == ["z", "x"]
    assert all(not isinstance(n, Split) or n.feature < 2 for n in mine.nodes)
    s = np.array(states, dtype=np.float64)
    full = np.asarray(evaluate(policy, with_embedding(s, np.array(omega))))
    assert np.array_equal(np.asarray(evaluate(mine, s)), full)


def test_exported_embedding_inputs_are_declared_on_the_embedding_range() -> None:
    model, dataset = trained()
    policy = dataset_policy(model.model, dataset)
    emb = [i for i in policy.inputs if i.role == "embedding"]
    assert [(i.name, i.low, i.high) for i in emb] == [("omega0", 0.0, 1.0), ("omega1", 0.0, 1.0)]
    assert policy.actions == ("y0", "y1")
    assert float(model.embeddings.min()) >= 0.0 and float(model.embeddings.max()) <= 1.0
    with pytest.raises(ValueError):
        person_policy(policy, [0.5])
