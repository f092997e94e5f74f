"""WindowBatch -> torch, and the memory sequence layout."""

import numpy as np
import pytest
import torch

from pomdiffuser.batch import batch_memory_inputs, to_torch
from pomdp_plan_bench.data.windows import WindowBatch
from pomdp_plan_bench.errors import InvalidBatch


def window_batch(discrete: bool = True, mask: np.ndarray | None = None) -> WindowBatch:
    rng = np.random.default_rng(0)
    b, l, h, d = 2, 4, 3, 5
    acts = (
        (lambda n: rng.integers(0, 4, (b, n)))
        if discrete
        else (lambda n: rng.normal(size=(b, n, 2)).astype(np.float32))
    )
    if mask is None:
        mask = np.array([[False, True, True, True], [True] * 4])
    return WindowBatch(
        context_obs=rng.normal(size=(b, l, d)).astype(np.float32),
        context_actions=acts(l),
        plan_obs=rng.normal(size=(b, h, d)).astype(np.float32),
        plan_actions=acts(h),
        goal=np.zeros((b, 0), np.float32),
        mask=mask,
    )


@pytest.mark.parametrize("discrete", [True, False])
def test_to_torch_keeps_shapes_and_dtypes(discrete):
    wb = window_batch(discrete)
    tb = to_torch(wb, "cpu")
    assert tb.context_obs.dtype == torch.float32 and tb.mask.dtype == torch.bool
    assert tb.context_actions.dtype == (torch.int64 if discrete else torch.float32)
    assert tb.goal.shape == (2, 0) and len(tb) == 2
    np.testing.assert_array_equal(tb.plan_obs.numpy(), wb.plan_obs)


def test_mask_that_is_not_left_padded_is_refused():
    with pytest.raises(InvalidBatch, match="row 0 is not left-padded"):
        to_torch(window_batch(mask=np.array([[True, False, True, True], [True] * 4])))


def test_memory_inputs_pair_each_obs_with_the_previous_action():
    tb = to_torch(window_batch())
    m = batch_memory_inputs(tb)
    assert m.obs.shape == (2, 5, 5) and m.mask[:, -1].all()
    torch.testing.assert_close(m.obs[:, -1], tb.plan_obs[:, 0])
    torch.testing.assert_close(m.prev_actions[:, 1:], tb.context_actions)
    assert m.mask[0].tolist() == [False, True, True, True, True]
