"""PNT training details: the mutual-information term must not collapse the embeddings."""

from __future__ import annotations

import torch

from icct.pnt.posterior import Posterior, mutual_information_loss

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
