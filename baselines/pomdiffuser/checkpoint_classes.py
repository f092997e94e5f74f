"""The classes a checkpoint names by class name, in explicit tables: its model and its config blob's configs.

`load_checkpoint` reads these tables, so loading depends on no module having been imported for its
side effect. The memories' and planners' config classes come from `pomdiffuser.components`, so a
registered memory's checkpoint loads once its registration has run.
"""

from __future__ import annotations

from pomdiffuser.autoencoder import AutoencoderConfig
from pomdiffuser.autoregressive import AutoregressiveConfig, AutoregressiveTransformer
from pomdiffuser.components import MEMORIES, PLANNERS
from pomdiffuser.diffusion import DiffusionConfig
from pomdiffuser.homogeneous import HomogeneousDiffuser, HomogeneousDiffuserConfig
from pomdiffuser.inverse_dynamics import InverseDynamicsConfig
from pomdiffuser.layers import ActionSpec
from pomdiffuser.model_base import PlanningModel
from pomdiffuser.null_diffuser import NullDiffuser
from pomdiffuser.pomdiffuser import POMDiffuser, POMDiffuserConfig
from pomdp_plan_bench.errors import InvalidModelConfig

MODEL_CLASSES: dict[str, type[PlanningModel]] = {
    cls.__name__: cls for cls in (POMDiffuser, NullDiffuser, HomogeneousDiffuser, AutoregressiveTransformer)
}

# the configs of the models and of the parts every model may have; memories and planners are in their tables
MODEL_CONFIGS: tuple[type, ...] = (
    ActionSpec,
    AutoencoderConfig,
    AutoregressiveConfig,
    DiffusionConfig,
    HomogeneousDiffuserConfig,
    InverseDynamicsConfig,
    POMDiffuserConfig,
)


def model_class(name: str) -> type[PlanningModel]:
    """The model class a checkpoint's "class" entry names."""
    if name not in MODEL_CLASSES:
        raise InvalidModelConfig(
            f"the checkpoint's model class {name!r} is unknown; expected one of {sorted(MODEL_CLASSES)} "
            "(pomdiffuser.checkpoint_classes.MODEL_CLASSES)."
        )
    return MODEL_CLASSES[name]


def config_classes() -> dict[str, type]:
    """Every config class a checkpoint's config blob may name, by class name (registered components' included)."""
    out: dict[str, type] = {}
    for cls in (*MODEL_CONFIGS, *MEMORIES.config_classes(), *PLANNERS.config_classes()):
        held = out.setdefault(cls.__name__, cls)
        if held is not cls:
            raise InvalidModelConfig(
                f"two config classes are named {cls.__name__} ({held.__module__} and {cls.__module__}); "
                "checkpoints store configs by class name, so rename the registered one."
            )
    return out
