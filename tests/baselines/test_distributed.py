"""Data-parallel training on CPU: two gloo ranks under torchrun against one process, resume, failures.

Two ranks of batch B/2 each compute the step one process computes with `micro_batches = 2` over
the same window streams: DDP averages the two gradients, the process accumulates them. They agree
up to the order of float additions; the tolerance below (1e-5) is 30x what was measured (3e-7).
"""

from __future__ import annotations

import csv
import os
import shutil
import sys
import time
from pathlib import Path

import pytest
import torch

sys.path.insert(0, os.path.dirname(__file__))
from training_fixtures import minari_session_root, tiny_config, tiny_config_text, tiny_run  # noqa: F401
from typer.testing import CliRunner

from pomdiffuser.training import train
from pomdiffuser.training.data import load_training_data
from pomdiffuser.training.distributed import launch, rank_options, torchrun_command
from pomdp_plan_bench.cli import app
from pomdp_plan_bench.errors import DistributedTrainingError, InvalidTrainConfig

TOL = 1e-5
STEPS = 4


def _losses(out: Path) -> list[float]:
    return [float(r["loss"]) for r in csv.DictReader(open(out / "log.csv"))]


def _weights(out: Path) -> dict[str, torch.Tensor]:
    return torch.load(out / "model.pt", weights_only=True)["state_dict"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory, minari_session_root):
    """Two gloo ranks: 2 steps, interrupted (a copy kept), then resumed to STEPS; and the config file."""
    root = tmp_path_factory.mktemp("ddp")
    old_cache = os.environ.get("POMDP_BENCH_CACHE")
    os.environ["POMDP_BENCH_CACHE"] = str(root / "cache")  # the ranks' memory-mapped flat copy
    config = root / "tiny.toml"
    config.write_text(tiny_config_text(root / "two", steps=STEPS))
    load_training_data(tiny_config(root / "unused").data)  # build the dataset once, before the ranks start
    launch(config, 2, ["--quiet", "--stop-after", "2"], timeout_s=300)
    shutil.copytree(root / "two", root / "two-at-2")
    resumed = CliRunner().invoke(app, ["train", str(config), "--nproc", "2"])  # the command launches the same ranks
    assert resumed.exit_code == 0, resumed.output
    one = root / "one"
    train(tiny_config(one, steps=STEPS), tiny_run(one, micro_batches=2), progress=False)
    yield {"root": root, "config": config, "two": root / "two", "two_at_2": root / "two-at-2", "one": one}
    if old_cache is None:
        os.environ.pop("POMDP_BENCH_CACHE", None)
    else:
        os.environ["POMDP_BENCH_CACHE"] = old_cache


def test_two_ranks_equal_one_process_with_the_same_global_batch(runs):
    two, one = _losses(runs["two"]), _losses(runs["one"])
    assert len(two) == len(one) == STEPS // 2  # log_every = 2
    assert two == pytest.approx(one, rel=TOL)
    w2, w1 = _weights(runs["two"]), _weights(runs["one"])
    assert w2.keys() == w1.keys()
    for k in w1:
        torch.testing.assert_close(w2[k], w1[k], rtol=TOL, atol=TOL)


def test_a_two_rank_run_resumes_with_two_ranks(runs):
    state = torch.load(runs["two"] / "train_state.pt", weights_only=True)
    assert state["step"] == STEPS and state["world_size"] == 2 and len(state["sampler"]) == 2
    assert torch.load(runs["two_at_2"] / "train_state.pt", weights_only=True)["step"] == 2


def test_a_two_rank_checkpoint_loads_and_resumes_in_one_process(runs, tmp_path):
    from pomdiffuser.agent import load

    load(None, runs["two"] / "model.pt", seed=0)  # the scoring agent loads a 2-rank model.pt
    out = tmp_path / "resumed"
    shutil.copytree(runs["two_at_2"], out)
    result = train(tiny_config(out, steps=STEPS), tiny_run(out, micro_batches=2), progress=False)
    assert result.step == STEPS
    for k, v in _weights(runs["one"]).items():
        torch.testing.assert_close(_weights(out)[k], v, rtol=TOL, atol=TOL)


def test_resuming_with_another_number_of_streams_names_the_fix(runs, tmp_path):
    out = tmp_path / "other"
    shutil.copytree(runs["two_at_2"], out)
    with pytest.raises(
        DistributedTrainingError, match=r"2 rank\(s\) x 1 micro-batch\(es\) = 2 window streams.*--nproc"
    ):
        train(tiny_config(out, steps=STEPS), tiny_run(out), progress=False)


@pytest.mark.parametrize("fault", ["die", pytest.param("stall", marks=pytest.mark.slow)])
def test_a_rank_that_dies_or_stalls_fails_the_run(runs, tmp_path, monkeypatch, fault):
    monkeypatch.setenv("FAULT", fault)
    script = Path(__file__).with_name("ddp_faulty_rank.py")
    # a stalled rank holds the others in an all-reduce until the collective timeout (3 s here)
    config = tmp_path / "tiny.toml"
    config.write_text(
        tiny_config_text(tmp_path / "out", steps=STEPS).replace("[run]\n", "[run]\ndist_timeout_minutes = 0.05\n")
    )
    t0 = time.perf_counter()
    with pytest.raises(DistributedTrainingError, match="failed .torchrun exit code"):
        launch(config, 2, ["--quiet"], timeout_s=240, entry=[str(script)])
    assert time.perf_counter() - t0 < 240


def test_rank_options_round_trip_through_the_rank_parser():
    from pomdiffuser.train import overrides, parser

    tr = overrides(
        out="runs/x", steps=5, minutes=1.5, device="cpu", seed=3, micro_batches=2, precision="bf16", compile=False
    )
    sets = ["train.batch_size=2", "model.planner_args={dim = 16, dim_mults = [1, 2]}"]
    a = parser().parse_args(["cfg.toml", *rank_options(tr, sets)])
    assert overrides(a.out, a.steps, a.minutes, a.device, a.seed, a.micro_batches, a.precision, a.compile) == tr
    assert a.sets == sets


def test_a_bad_rank_count_is_a_config_error():
    with pytest.raises(InvalidTrainConfig, match="--nproc 0"):
        torchrun_command("cfg.toml", 0)


def test_the_train_command_reports_a_bad_rank_count_in_one_line(runs):
    result = CliRunner().invoke(app, ["train", str(runs["config"]), "--nproc", "0"])
    assert result.exit_code == 2 and "--nproc 0 is invalid" in result.output and "Traceback" not in result.output


def test_a_batch_that_does_not_split_over_the_streams_names_the_fix(tmp_path, minari_session_root):
    with pytest.raises(InvalidTrainConfig, match="divisible by 3"):  # batch_size 8
        train(tiny_config(tmp_path / "odd"), tiny_run(tmp_path / "odd", micro_batches=3), progress=False)
