"""The one-digit SMNIST reference (benchmarks/smnist_one_digit.py) lies between memoryless and the context-oracle."""

import os
from pathlib import Path

import pytest

from pomdp_plan_bench.scoring.harness import ScoreConfig, score

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def _importable(tmp_path, monkeypatch):
    monkeypatch.setenv("POMDP_BENCH_CARDS", str(tmp_path / "cards"))
    # the scorer runs the agent in its own process, which finds `benchmarks` through PYTHONPATH
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    monkeypatch.syspath_prepend(str(ROOT))


def test_knowing_the_second_digit_halves_the_memoryless_error():
    one = score(ScoreConfig(env_id="SMNIST-v0", agent="benchmarks.smnist_one_digit:second_digit", episodes=4))
    memoryless = score(ScoreConfig(env_id="SMNIST-v0", agent="memoryless", episodes=4))
    assert one.failed == 0
    ratio = one.metrics["mse"].mean / memoryless.metrics["mse"].mean
    # the first digit's error remains, the second's is gone: about half (0.0671 / 0.1347 on 500 pairs)
    assert 0.3 < ratio < 0.7, ratio
    assert one.metrics["pair_accuracy"].mean > memoryless.metrics["pair_accuracy"].mean


def test_it_refuses_a_checkpoint_and_an_upscaled_task():
    from benchmarks.smnist_one_digit import second_digit
    from pomdp_plan_bench.errors import AgentError
    from pomdp_plan_bench.scoring.harness import make_task_spec

    with pytest.raises(AgentError, match="takes no checkpoint"):
        second_digit(make_task_spec("SMNIST-v0"), Path("x.pt"), 0)
    with pytest.raises(AgentError, match="only the 28x28"):
        second_digit(make_task_spec("SMNIST-3.5k-v0"), None, 0)
