"""The scheduling and taxi datasets, the pairwise (counterfactual) encoding, and the exact
export of a pairwise tree."""

from __future__ import annotations

import numpy as np
import torch

from icct.ir import Split, evaluate
from icct.pnt import PNTConfig, dataset_policy, make_dataset, train_pnt
from icct.pnt.adaptation import with_embedding
from icct.pnt.datasets.scheduling import OPTION_NAMES
from icct.pnt.samples import decide, decision_rows, training_rows

torch.set_num_threads(1)
COL = {n: i for i, n in enumerate(OPTION_NAMES)}


def test_scheduling_demonstrators_choose_by_eq_6_7() -> None:
    data = make_dataset("scheduling", 5, n_train=12, n_test=3)
    for person in data.train + data.test:
        rho1, rho2, rho3 = person.strategy["rho"]
        assert {rho1, rho2, rho3} <= {0, 1}
        assert person.options is not None and person.options.shape[1:] == (20, 14)
        assert len(set(person.actions.tolist())) == person.decisions  # each task once
        for t, a in enumerate(person.actions):
            f = person.options[t]
            j = np.rint(f[:, COL["id"]] * 19)
            h_id = (rho3 * j - (1 - rho3) * j) / (20 * 7)
            score = (
                -rho1 * np.rint(80 * f[:, COL["deadline"]])
                - rho2 * np.rint(6 * f[:, COL["distance"]]) / 7
                + h_id
            )
            ok = f[:, COL["available"]] == 1
            assert ok[a] and f[a, COL["enabled"]] == 1 and f[a, COL["occupied"]] == 0
            assert score[a] >= score[ok].max() - 1e-12
    again = make_dataset("scheduling", 5, n_train=12, n_test=3)
    assert np.array_equal(again.test[2].options, data.test[2].options)


def test_pairwise_rows_follow_eq_6_4_to_6_6() -> None:
    data = make_dataset("scheduling", 1, n_train=2, n_test=1)
    person = data.train[0]
    rows, labels, decision = training_rows(data, person)
    assert len(rows) == person.decisions * 2 * 19 and labels.sum() == person.decisions * 19
    t, a = 0, int(person.actions[0])
    first = rows[decision == t]
    positive = first[labels[decision == t] == 1]
    assert np.allclose(positive[:, 3:], person.options[t, a] - np.delete(person.options[t], a, 0))
    assert np.allclose(positive[:, :3], person.context[t])
    all_rows = decision_rows(data, person)
    assert all_rows.shape == (person.decisions, 20 * 19, 3 + 14)
    pairs = [(x, y) for x in range(20) for y in range(20) if x != y]
    probs = np.zeros((person.decisions, len(pairs), 2))
    for r, (x, _) in enumerate(pairs):
        probs[:, r, 1] = x == person.actions
    assert np.array_equal(decide(data, probs), person.actions)


def test_pairwise_export_equals_the_discretized_torch_model() -> None:
    data = make_dataset("scheduling", 2, n_train=6, n_test=2)
    model = train_pnt(
        data,
        PNTConfig(depth=3, embedding_dim=2, epochs=2, pretrain_epochs=1, batch_size=256, seed=2),
    )
    policy = dataset_policy(model.model, data)
    assert policy.actions == ("prefer_other", "prefer_this")
    assert [i.name for i in policy.inputs if i.role == "embedding"] == ["omega0", "omega1"]
    rng = np.random.default_rng(0)
    rows = np.concatenate(
        [
            with_embedding(decision_rows(data, p).reshape(-1, 17), rng.random(2))
            for p in data.test + data.train[:2]
        ]
    )
    with torch.no_grad():
        crisp = model.model.discretized()(torch.tensor(rows, dtype=torch.float32)).argmax(1)
    ir = np.asarray(evaluate(policy, rows))
    differ = np.nonzero(ir != crisp.numpy())[0]
    near = [
        any(
            isinstance(n, Split)
            and abs(rows[i, n.feature] - n.threshold) <= 1e-6 * max(1.0, abs(n.threshold))
            for n in policy.nodes
        )
        for i in differ
    ]
    assert all(near) and len(differ) <= 0.001 * len(rows)


def test_taxi_demonstrators_follow_their_own_trees() -> None:
    clean = make_dataset("taxi", 3, n_train=8, n_test=2, noise=0.0)
    noisy = make_dataset("taxi", 3, n_train=8, n_test=2, noise=0.3)
    for person in clean.train:
        s = person.context
        assert np.all(s[:, :3].sum(axis=1) == 1) and s[:, 3:].min() >= 0 and s[:, 3:].max() <= 3
        tests, leaves = person.strategy["tests"], person.strategy["leaves"]
        for row, a in zip(s, person.actions, strict=True):
            node = 0
            for _ in range(2):
                f, k = tests[node]
                node = 2 * node + (1 if row[f] >= k else 2)
            assert a == leaves[node - 3]
    assert {tuple(p.strategy["leaves"]) for p in clean.train} != {
        tuple(clean.train[0].strategy["leaves"])
    }
    assert any(
        not np.array_equal(p.actions, q.actions)
        for p, q in zip(clean.train, noisy.train, strict=True)
    )
