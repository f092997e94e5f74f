"""Training the POMDiffuser family: TOML experiment configs, the training loop, checkpoints.

pomdp-bench train baselines/configs/memorymaze2d-9x9-ssm-cpu.toml
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pomdiffuser.training.build import MODEL_KINDS, BuildInputs, ModelKind, build_model, register_model_kind
    from pomdiffuser.training.config import (
        ConfigFile,
        DataConfig,
        ExperimentConfig,
        ModelConfig,
        PlanConfig,
        TrainConfig,
        config_from_mapping,
        load_config,
        parse_config,
        parse_config_file,
        read_config,
    )
    from pomdiffuser.training.data import TrainingData, load_training_data
    from pomdiffuser.training.distributed import resolve_device
    from pomdiffuser.training.loop import LOG_FILE, MODEL_FILE, STATE_FILE, TrainResult, lr_factor, train
    from pomdiffuser.training.obs_layout import ObsLayout
    from pomdiffuser.training.run_options import RunOptions

# Each name is imported on first use: loading a checkpoint for sampling needs `config` and
# `obs_layout`, not the loop and the dataset readers (h5py, Minari) that `data` and `loop` import.
_HOME = {
    "MODEL_KINDS": "build",
    "BuildInputs": "build",
    "ModelKind": "build",
    "build_model": "build",
    "register_model_kind": "build",
    "ConfigFile": "config",
    "DataConfig": "config",
    "ExperimentConfig": "config",
    "ModelConfig": "config",
    "PlanConfig": "config",
    "TrainConfig": "config",
    "config_from_mapping": "config",
    "load_config": "config",
    "parse_config": "config",
    "parse_config_file": "config",
    "read_config": "config",
    "RunOptions": "run_options",
    "TrainingData": "data",
    "load_training_data": "data",
    "ObsLayout": "obs_layout",
    "LOG_FILE": "loop",
    "MODEL_FILE": "loop",
    "STATE_FILE": "loop",
    "TrainResult": "loop",
    "lr_factor": "loop",
    "train": "loop",
    "resolve_device": "distributed",
}


def __getattr__(name: str) -> object:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module 'pomdiffuser.training' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"pomdiffuser.training.{home}"), name)
    globals()[name] = value
    return value


__all__ = [
    "LOG_FILE",
    "MODEL_FILE",
    "MODEL_KINDS",
    "STATE_FILE",
    "BuildInputs",
    "ConfigFile",
    "DataConfig",
    "ExperimentConfig",
    "ModelConfig",
    "ModelKind",
    "ObsLayout",
    "PlanConfig",
    "RunOptions",
    "TrainConfig",
    "TrainResult",
    "TrainingData",
    "build_model",
    "config_from_mapping",
    "load_config",
    "load_training_data",
    "lr_factor",
    "parse_config",
    "parse_config_file",
    "read_config",
    "register_model_kind",
    "resolve_device",
    "train",
]
