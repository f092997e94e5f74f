"""POMDiffuser family (reference implementation): memory encoders (GRU, selective SSM, Transformer),
diffusion planners (Transformer decoder, temporal UNet), inverse dynamics, latent planning, and the
null / homogeneous / autoregressive baselines. Every model has `loss(batch)` and `plan(...)`.
The memories and planners a POMDiffuser is composed of are declared once, in `pomdiffuser.components`.

Import name `pomdiffuser` (the source lives under baselines/, which is not itself a package).
"""

from pomdiffuser.autoencoder import AutoencoderConfig, PlanAutoencoder
from pomdiffuser.autoregressive import AutoregressiveConfig, AutoregressiveTransformer
from pomdiffuser.batch import MemoryInputs, TorchBatch, memory_inputs, to_torch
from pomdiffuser.checkpoint_classes import load_checkpoint
from pomdiffuser.components import MEMORIES, PLANNERS, Component, register_memory, register_planner
from pomdiffuser.config_io import config_from_dict, config_to_dict
from pomdiffuser.diffusion import DiffusionConfig, GaussianDiffusion
from pomdiffuser.homogeneous import HomogeneousDiffuser, HomogeneousDiffuserConfig
from pomdiffuser.inverse_dynamics import InverseDynamics, InverseDynamicsConfig
from pomdiffuser.layers import ActionSpec
from pomdiffuser.memory.base import Memory, MemoryTokens
from pomdiffuser.memory.gru import GRUMemory, GRUMemoryConfig
from pomdiffuser.memory.ssm import SelectiveSSM, SSMMemory, SSMMemoryConfig
from pomdiffuser.memory.transformer import TransformerMemory, TransformerMemoryConfig
from pomdiffuser.model_base import PlanningModel, SampledPlan, save_checkpoint
from pomdiffuser.null_diffuser import NullDiffuser
from pomdiffuser.planner.denoiser import TransformerDenoiser, TransformerDenoiserConfig
from pomdiffuser.planner.unet1d import UNet1D, UNet1DConfig
from pomdiffuser.pomdiffuser import POMDiffuser, POMDiffuserConfig, build_memory, build_planner

__all__ = [
    "MEMORIES",
    "PLANNERS",
    "ActionSpec",
    "AutoencoderConfig",
    "AutoregressiveConfig",
    "AutoregressiveTransformer",
    "Component",
    "DiffusionConfig",
    "GRUMemory",
    "GRUMemoryConfig",
    "GaussianDiffusion",
    "HomogeneousDiffuser",
    "HomogeneousDiffuserConfig",
    "InverseDynamics",
    "InverseDynamicsConfig",
    "Memory",
    "MemoryInputs",
    "MemoryTokens",
    "NullDiffuser",
    "POMDiffuser",
    "POMDiffuserConfig",
    "PlanAutoencoder",
    "PlanningModel",
    "SampledPlan",
    "SSMMemory",
    "SSMMemoryConfig",
    "SelectiveSSM",
    "TorchBatch",
    "TransformerDenoiser",
    "TransformerDenoiserConfig",
    "TransformerMemory",
    "TransformerMemoryConfig",
    "UNet1D",
    "UNet1DConfig",
    "build_memory",
    "build_planner",
    "config_from_dict",
    "config_to_dict",
    "load_checkpoint",
    "memory_inputs",
    "register_memory",
    "register_planner",
    "save_checkpoint",
    "to_torch",
]
