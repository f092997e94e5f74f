"""Shared by the baselines tests: one torch thread per test.

The models here are tiny; on a shared 2-core machine torch's thread pool then spends more time
spinning against other processes than computing (steps measured 50x slower under load).
"""

import pytest
import torch


@pytest.fixture(autouse=True)
def _one_torch_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
