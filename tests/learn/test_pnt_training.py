"""PNT training details: the mutual-information term must not collapse the embeddings; the
annealed feature selector ends hard."""

from __future__ import annotations

from itertools import pairwise

import torch

from icct.pnt.model import PNT
from icct.pnt.posterior import Posterior, mutual_information_loss
from icct.pnt.training import PNTConfig, selector_tau

torch.set_num_threads(1)


def test_mutual_information_term_keeps_the_embedding_as_a_fixed_target() -> None:
    torch.manual_seed(0)
    posterior = Posterior(4, 2, 3)
    state = torch.rand(8, 4)
    pmf = torch.softmax(torch.rand(8, 2, requires_grad=True), dim=1)
    omega = torch.rand(8, 3, requires_grad=True)
    mutual_information_loss(posterior, state, pmf, omega).backward()
    assert omega.grad is None
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in posterior.parameters())


def test_selector_anneals_from_soft_to_the_hard_selector() -> None:
    config = PNTConfig(epochs=12, anneal_fraction=0.75, tau_start=1.0, tau_end=0.05)
    taus = [selector_tau(config, e) for e in range(12)]
    assert taus[0] == 1.0 and abs(taus[8] - 0.05) < 1e-12
    assert all(a > b for a, b in pairwise(taus[:9]))
    assert taus[9:] == [None, None, None]
    assert selector_tau(PNTConfig(), 0) is None


def test_soft_selector_blends_features_and_never_reaches_the_discretized_tree() -> None:
    torch.manual_seed(0)
    model = PNT(3, 2, 1, 2)
    x = torch.rand(16, 4)
    hard = model(x)
    model.selector_tau = 1.0
    assert not torch.allclose(model(x), hard)
    crisp = model.discretized()
    model.selector_tau = None
    assert torch.equal(crisp(x), model.discretized()(x))


def test_restarts_keep_the_initialisation_that_fits_the_training_people_best() -> None:
    from icct.pnt.datasets import make_dataset
    from icct.pnt.training import restart_seed, train_pnt, training_fit

    dataset = make_dataset("lowdim", 3, n_train=12, n_test=4)
    config = PNTConfig(depth=2, embedding_dim=1, epochs=3, pretrain_epochs=1, seed=3)
    fits = [
        training_fit(
            train_pnt(dataset, PNTConfig(**{**config.as_dict(), "seed": restart_seed(3, r)})),
            dataset,
        )
        for r in range(3)
    ]
    best = train_pnt(dataset, PNTConfig(**{**config.as_dict(), "restarts": 3}))
    assert best.restart == max(range(3), key=lambda r: (fits[r], -r))
    assert training_fit(best, dataset) == max(fits)
    assert restart_seed(3, 0) == 3 and len({restart_seed(3, r) for r in range(5)}) == 5
