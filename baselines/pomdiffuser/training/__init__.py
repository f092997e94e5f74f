"""Training the POMDiffuser family: TOML experiment configs, the training loop, checkpoints.

pomdp-bench train baselines/configs/memorymaze2d-9x9-ssm-cpu.toml
"""

from pomdiffuser.training.build import build_model
from pomdiffuser.training.config import (
    DataConfig,
    ExperimentConfig,
    ModelConfig,
    PlanConfig,
    TrainConfig,
    config_from_mapping,
    load_config,
    parse_config,
)
from pomdiffuser.training.data import ObsLayout, TrainingData, load_training_data
from pomdiffuser.training.loop import (
    LOG_FILE,
    MODEL_FILE,
    STATE_FILE,
    TrainResult,
    lr_factor,
    resolve_device,
    train,
)

__all__ = [
    "LOG_FILE",
    "MODEL_FILE",
    "STATE_FILE",
    "DataConfig",
    "ExperimentConfig",
    "ModelConfig",
    "ObsLayout",
    "PlanConfig",
    "TrainConfig",
    "TrainResult",
    "TrainingData",
    "build_model",
    "config_from_mapping",
    "load_config",
    "load_training_data",
    "lr_factor",
    "parse_config",
    "resolve_device",
    "train",
]
