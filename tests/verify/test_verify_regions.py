"""verify.regions: its float walk finds exactly the leaves and bounds of icct.ir.leaf_boxes."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from icct.ir import Policy, domain_box, leaf_boxes
from tests.support.strategies import policies
from verify.regions import leaf_float_bounds, regions


@settings(max_examples=300, deadline=None)
@given(policies(), st.integers(0, 2**32 - 1))
def test_float_walk_equals_leaf_boxes(policy: Policy, seed: int) -> None:
    rng = np.random.default_rng(seed)
    box = None
    if policy.inputs and rng.random() < 0.5:  # a random sub-box, some sides unbounded
        i = int(rng.integers(len(policy.inputs)))
        inp = policy.inputs[i]
        lo = inp.low if inp.low is not None else -10.0
        hi = inp.high if inp.high is not None else 10.0
        a, b = sorted(rng.uniform(lo, hi, 2)) if hi > lo else (lo, hi)
        box = {inp.name: (float(a), float(b))}
    region = domain_box(policy, box)
    ids, lo, hi, open_low, open_high = leaf_float_bounds(policy, region)
    boxes = leaf_boxes(policy, region)
    assert ids == list(boxes)
    for r, leaf_box in enumerate(boxes.values()):
        for i, iv in enumerate(leaf_box):
            assert (lo[r, i], hi[r, i]) == iv.float_bounds()
            assert open_low[r, i] == (not iv.low_closed and np.isfinite(iv.low))
            assert open_high[r, i] == (not iv.high_closed and np.isfinite(iv.high))
    reg = regions(policy, box)
    assert list(reg.leaf) == ids and not reg.lo.flags.writeable
