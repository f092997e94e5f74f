"""Tiny experiment configs and a private dataset folder shared by the training / agent / probing tests."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from pomdiffuser.training.config import ExperimentConfig, parse_config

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
log_every = 2
checkpoint_every = 100
device = "cpu"
out_dir = "{out}"
[plan]
steps = 3
"""


def tiny_config(out: Path, steps: int = 6, kind: str = "pomdiffuser", memory: str = "ssm") -> ExperimentConfig:
    text = TINY_TOML.format(kind=kind, memory=memory, steps=steps, out=str(out))
    if kind != "pomdiffuser":  # memory_args belong to a POMDiffuser memory only
        text = text.replace("[model.memory_args]\nd_model = 16\nnum_layers = 1\n", "")
    return parse_config(text, "tiny test config")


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
