"""What the tree's gradients reach, and that acting without a gradient computes the same."""

from __future__ import annotations

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from icct.models import ICCT, IDCT
from tests.support.models_helpers import randomize_signs


def _pair(credit: str) -> tuple[ICCT, ICCT]:
    torch.manual_seed(0)
    chosen = ICCT(5, 2, 4, 2, dtype=torch.float64)
    other = ICCT(5, 2, 4, 2, credit=credit, dtype=torch.float64)
    other.load_state_dict(chosen.state_dict())
    return chosen, other


def test_credit_all_trains_every_coefficient_with_the_same_forward() -> None:
    chosen, every = _pair("all")
    x = torch.randn(64, 5, dtype=torch.float64)
    y0, y1 = chosen(x), every(x)
    assert torch.equal(y0, y1)
    y0.sum().backward()
    y1.sum().backward()
    used = chosen.selection()[0].detach() > 0.5
    assert torch.all(chosen.leaf_weight.grad[~used] == 0)  # the paper's selection
    assert torch.all(every.leaf_weight.grad[~used] != 0)
    assert torch.equal(chosen.leaf_weight.grad[used], every.leaf_weight.grad[used])
    assert torch.equal(chosen.leaf_selector.grad, every.leaf_selector.grad)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    leaves=st.sampled_from([1, 2, 8]),
    features=st.sampled_from([0, 1, 3, None]),
)
def test_forward_without_gradient_is_the_forward_with_it(
    seed: int, leaves: int, features: int | None
) -> None:
    torch.manual_seed(seed)
    tree = ICCT(4, 2, leaves, features, dtype=torch.float64)
    randomize_signs(tree, seed)
    if features:
        with torch.no_grad():  # ties in the selector: picked in index order either way
            tree.leaf_selector.copy_(torch.randint(0, 3, tree.leaf_selector.shape))
    x = torch.randn(200, 4, dtype=torch.float64) * 3
    with_grad = tree(x)
    with torch.no_grad():
        without = tree(x)
    assert torch.equal(with_grad.detach(), without)
    idct = IDCT(4, 3, leaves, dtype=torch.float64)
    randomize_signs(idct, seed + 1)
    probs = idct(x)
    with torch.no_grad():
        assert torch.equal(probs.detach(), idct(x))
