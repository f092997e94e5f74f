"""Shared by the tests of the research scripts: the scripts import by name, one torch thread per test.

The scripts are not a package: their folder goes on sys.path, as `python experiments/NAME.py` puts
it there. The models here are tiny; on a shared 2-core machine torch's thread pool spends more time
spinning against other processes than computing (as in tests/baselines/conftest.py).
"""

import sys
from pathlib import Path

import pytest

EXPERIMENTS = str(Path(__file__).resolve().parents[1])
if EXPERIMENTS not in sys.path:
    sys.path.insert(0, EXPERIMENTS)


@pytest.fixture(autouse=True)
def _one_torch_thread():
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
