"""Tiny experiment configs and a private dataset folder shared by the training / agent / probing tests."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from pomdiffuser.training.config import ExperimentConfig, parse_config
from pomdiffuser.training.run_options import RunOptions

# The first 2 episodes (2 maps x 1,000 steps) of the mini maze card: built in about a second.
TINY_TOML = """
name = "tiny"
[data]
dataset = "memorymaze2d-9x9-mini"
episodes = 2
context_length = 12
horizon = 8
[model]
kind = "{kind}"
memory = "{memory}"
[model.memory_args]
d_model = 16
num_layers = 1
[model.planner_args]
d_model = 32
num_layers = 1
num_heads = 2
[model.diffusion]
num_steps = 10
[model.inverse_dynamics]
d_model = 16
num_layers = 1
num_heads = 2
[train]
steps = {steps}
batch_size = 8
warmup_steps = 2
lr = 1e-3
[plan]
steps = 3
"""


# Where and how the tiny experiment trains, for a config file that torchrun's ranks read.
TINY_RUN_TOML = """
[run]
out_dir = "{out}"
device = "cpu"
log_every = 2
checkpoint_every = 100
"""


def tiny_config_text(out: Path, steps: int = 6) -> str:
    """The tiny config as a file's text, its [run] table training into `out`."""
    return TINY_TOML.format(kind="pomdiffuser", memory="ssm", steps=steps) + TINY_RUN_TOML.format(out=str(out))


def tiny_config(out: Path, steps: int = 6, kind: str = "pomdiffuser", memory: str = "ssm") -> ExperimentConfig:
    """The tiny experiment (`out`: where its run goes, see `tiny_run`; kept for the call sites' symmetry)."""
    text = TINY_TOML.format(kind=kind, memory=memory, steps=steps)
    if kind != "pomdiffuser":  # memory_args belong to a POMDiffuser memory only
        text = text.replace("[model.memory_args]\nd_model = 16\nnum_layers = 1\n", "")
    return parse_config(text, "tiny test config")


def tiny_run(out: Path, **options: object) -> RunOptions:
    """The tiny experiment's run options: on the CPU, into `out`, logging every 2 steps."""
    defaults: dict[str, object] = {"out_dir": str(out), "device": "cpu", "log_every": 2, "checkpoint_every": 100}
    return RunOptions(**{**defaults, **options})  # type: ignore[arg-type]


@pytest.fixture(scope="session")
def minari_session_root(tmp_path_factory):
    """One private Minari folder for these tests (the tiny dataset is built into it once)."""
    root = tmp_path_factory.mktemp("minari")
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    yield root
    if old is None:
        os.environ.pop("MINARI_DATASETS_PATH", None)
    else:
        os.environ["MINARI_DATASETS_PATH"] = old
