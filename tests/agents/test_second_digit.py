"""The one-digit SMNIST reference (pomdp_plan_bench.agents.second_digit) lies between memoryless and the context-oracle."""

from pathlib import Path

import pytest

from pomdp_plan_bench.agents.second_digit import smnist
from pomdp_plan_bench.errors import AgentError
from pomdp_plan_bench.scoring.harness import ScoreConfig, make_task_spec, score

AGENT = "pomdp_plan_bench.agents.second_digit:smnist"


@pytest.fixture(autouse=True)
def _no_cards(tmp_path, monkeypatch):
    monkeypatch.setenv("POMDP_BENCH_CARDS", str(tmp_path / "cards"))


def test_knowing_the_second_digit_halves_the_memoryless_error():
    one = score(ScoreConfig(env_id="SMNIST-v0", agent=AGENT, episodes=4))
    memoryless = score(ScoreConfig(env_id="SMNIST-v0", agent="memoryless", episodes=4))
    assert one.failed == 0
    ratio = one.metrics["mse"].mean / memoryless.metrics["mse"].mean
    # the first digit's error remains, the second's is gone: about half (0.0671 / 0.1347 on 500 pairs)
    assert 0.3 < ratio < 0.7, ratio
    assert one.metrics["pair_accuracy"].mean > memoryless.metrics["pair_accuracy"].mean


def test_it_refuses_a_checkpoint_and_an_upscaled_task():
    with pytest.raises(AgentError, match="loads no checkpoint"):
        smnist(make_task_spec("SMNIST-v0"), Path("x.pt"), 0)
    with pytest.raises(AgentError, match="only the 28x28"):
        smnist(make_task_spec("SMNIST-3.5k-v0"), None, 0)
