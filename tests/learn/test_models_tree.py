"""ICCT/IDCT modules: crisp routing, straight-through gradients, leaf variants, counts."""

from __future__ import annotations

import pytest
import torch

from icct.ir import stats
from icct.models import (
    ICCT,
    IDCT,
    active_parameters,
    diff_argmax,
    to_policy,
    top_e,
    trainable_parameters,
)


def test_diff_argmax_is_exactly_one_hot_with_softmax_gradient() -> None:
    q = torch.tensor(
        [[0.3, 1.7, -2.0], [-1e-17, 0.0, -1.0]], dtype=torch.float64, requires_grad=True
    )
    h = diff_argmax(q)
    assert h.tolist() == [[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]]
    (h * torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64)).sum().backward()
    soft = torch.softmax(q.detach(), dim=-1)
    expected = soft * (
        torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64)
        - (soft * torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64)).sum(-1, keepdim=True)
    )
    torch.testing.assert_close(q.grad, expected)


def test_top_e_never_picks_a_feature_twice() -> None:
    q = torch.tensor([[0.0, 0.0, 0.0, 0.0], [0.1, 0.9, 0.5, 0.9]])
    chosen, order = top_e(q, 3)
    assert order.tolist() == [[0, 1, 2], [1, 3, 2]]
    assert chosen.tolist() == [[1.0, 1.0, 1.0, 0.0], [0.0, 1.0, 1.0, 1.0]]


@pytest.mark.parametrize("leaves", [0, 3, 6, -4, 2.0])
def test_leaves_must_be_a_power_of_two(leaves: object) -> None:
    with pytest.raises(ValueError, match="power of two"):
        ICCT(3, 1, leaves)  # type: ignore[arg-type]


def test_bad_configurations_are_refused() -> None:
    with pytest.raises(ValueError, match="features"):
        ICCT(3, 1, 4, 4)
    with pytest.raises(ValueError, match="l1"):
        ICCT(3, 1, 4, 2, l1=0.1)
    with pytest.raises(ValueError, match="mode"):
        ICCT(3, 1, 4, mode="fuzzy")  # type: ignore[arg-type]


def test_crisp_forward_uses_exactly_one_leaf() -> None:
    torch.manual_seed(0)
    model = ICCT(4, 2, 8, 2)
    x = torch.randn(300, 4)
    weight, mean = model.forward_leaves(x)
    assert set(weight.detach().unique().tolist()) <= {0.0, 1.0}
    assert (weight.detach().sum(dim=1) == 1).all()
    picked = weight.argmax(dim=1)
    values = model.leaf_values(x)[torch.arange(300), picked]
    assert torch.equal(mean.detach(), values.detach())


def test_gradients_reach_every_parameter_straight_through() -> None:
    torch.manual_seed(1)
    model = ICCT(4, 2, 8, 2)
    x = torch.randn(256, 4)
    model(x).pow(2).sum().backward()
    for name in ("node_weight", "comparator", "alpha", "leaf_selector", "leaf_weight", "leaf_bias"):
        grad = getattr(model, name).grad
        assert grad is not None and grad.abs().sum() > 0, name
    # every node weight entry, not only the selected one, learns (through the softmax)
    assert (model.node_weight.grad != 0).float().mean() > 0.9


def test_idct_gradients_and_distribution() -> None:
    torch.manual_seed(2)
    model = IDCT(4, 3, 4)
    x = torch.randn(128, 4)
    probs = model(x)
    torch.testing.assert_close(probs.sum(dim=1), torch.ones(128))
    torch.log(probs[:, 0]).sum().backward()
    for name in ("node_weight", "comparator", "alpha", "leaf_logits"):
        assert getattr(model, name).grad.abs().sum() > 0, name


def test_l1_penalty_uses_routing_and_has_gradient() -> None:
    torch.manual_seed(3)
    model = ICCT(4, 1, 4, None, l1=0.5)
    assert model.l1_penalty().item() == 0.0
    model.train()
    model(torch.randn(64, 4))
    penalty = model.l1_penalty()
    assert penalty.item() > 0
    penalty.backward()
    assert model.leaf_weight.grad.abs().sum() > 0


def test_gumbel_routes_randomly_in_training_and_crisply_in_eval() -> None:
    torch.manual_seed(4)
    model = ICCT(4, 1, 8, 1, gumbel=True)
    x = torch.randn(1, 4).expand(200, 4)
    model.train()
    assert model.route(x).argmax(dim=1).unique().numel() > 1
    model.eval()
    assert model.route(x).argmax(dim=1).unique().numel() == 1


@pytest.mark.parametrize(("leaves", "m", "e", "d_a"), [(4, 4, 2, 1), (16, 12, 3, 2)])
def test_parameter_counts_follow_chapter_7_7_1(leaves: int, m: int, e: int, d_a: int) -> None:
    n = leaves
    assert active_parameters(ICCT(m, d_a, n, e)) == (2 * e * d_a + d_a + 3) * n - 3
    assert active_parameters(ICCT(m, d_a, n, 0)) == (3 + d_a) * n - 3
    assert active_parameters(ICCT(m, d_a, n, None)) == (m * d_a + d_a + 3) * n - 3
    assert active_parameters(ICCT(m, d_a, n, None, l1=0.1)) == (m * d_a + d_a + 3) * n - 3
    assert active_parameters(ICCT(m, d_a, n, 0, mode="soft")) == (d_a + m + 2) * n - m - 2
    assert (
        active_parameters(ICCT(m, d_a, n, None, mode="soft")) == (m * d_a + d_a + m + 2) * n - m - 2
    )
    # The IR counts a split as 2 (feature, threshold): one fewer than the paper's 3 (no alpha).
    model = ICCT(m, d_a, n, e)
    assert stats(to_policy(model)).active_parameters == active_parameters(model) - (n - 1)
    # Trainable: per node m + 2; per sparse leaf output 3m plus nothing else.
    assert trainable_parameters(model) == (m + 2) * (n - 1) + 3 * m * d_a * n
