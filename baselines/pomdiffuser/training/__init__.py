"""Training the POMDiffuser family: TOML experiment configs, the training loop, checkpoints.

pomdp-bench train baselines/configs/memorymaze2d-9x9-ssm-cpu.toml
"""

from pomdiffuser.training.build import MODEL_KINDS, BuildInputs, ModelKind, build_model, register_model_kind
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
    "MODEL_KINDS",
    "STATE_FILE",
    "BuildInputs",
    "DataConfig",
    "ExperimentConfig",
    "ModelConfig",
    "ModelKind",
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
    "register_model_kind",
    "resolve_device",
    "train",
]
