"""Reading a checkpoint: the classes it names by class name, from explicit tables (its model and its config
blob's configs), and `load_checkpoint`.

`load_checkpoint` reads these tables, so loading depends on no module having been imported for its
side effect. The model classes and the models' config classes come from the model kinds
(`pomdiffuser.training.build.MODEL_KINDS`), the memories' and planners' config classes from
`pomdiffuser.components`, so a registered kind's or memory's checkpoint loads once its registration
has run.
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from pomdiffuser.autoencoder import AutoencoderConfig
from pomdiffuser.components import MEMORIES, PLANNERS
from pomdiffuser.config_io import config_from_dict
from pomdiffuser.diffusion import DiffusionConfig
from pomdiffuser.inverse_dynamics import InverseDynamicsConfig
from pomdiffuser.layers import ActionSpec
from pomdiffuser.model_base import PlanningModel
from pomdiffuser.training.build import MODEL_KINDS
from pomdp_plan_bench.errors import InvalidModelConfig

# the configs of the parts every model may have; the models' own are in MODEL_KINDS, memories' and planners' in theirs
PART_CONFIGS: tuple[type, ...] = (ActionSpec, AutoencoderConfig, DiffusionConfig, InverseDynamicsConfig)


def model_classes() -> dict[str, type[PlanningModel]]:
    """The model class of every kind, by class name (registered kinds' included)."""
    return {kind.model.__name__: kind.model for kind in MODEL_KINDS.values()}


def model_class(name: str) -> type[PlanningModel]:
    """The model class a checkpoint's "class" entry names."""
    classes = model_classes()
    if name not in classes:
        raise InvalidModelConfig(
            f"the checkpoint's model class {name!r} is unknown; expected one of {sorted(classes)} "
            "(the model classes of pomdiffuser.training.build.MODEL_KINDS, or a kind registered with "
            "register_model_kind)."
        )
    return classes[name]


def config_classes() -> dict[str, type]:
    """Every config class a checkpoint's config blob may name, by class name (registered components' included)."""
    out: dict[str, type] = {}
    kinds = tuple(kind.config for kind in MODEL_KINDS.values())
    for cls in (*PART_CONFIGS, *kinds, *MEMORIES.config_classes(), *PLANNERS.config_classes()):
        held = out.setdefault(cls.__name__, cls)
        if held is not cls:
            raise InvalidModelConfig(
                f"two config classes are named {cls.__name__} ({held.__module__} and {cls.__module__}); "
                "checkpoints store configs by class name, so rename the registered one."
            )
    return out


def load_checkpoint(path: str | os.PathLike, device: torch.device | str = "cpu") -> PlanningModel:
    """Rebuild the model from its config and load its weights on `device`."""
    blob = torch.load(Path(path), map_location=device, weights_only=True)
    cls = model_class(blob["class"])
    model = cls(config_from_dict(blob["config"], config_classes())).to(device)
    state = blob["state_dict"]
    missing, unexpected = sorted(set(model.state_dict()) - set(state)), sorted(set(state) - set(model.state_dict()))
    if missing or unexpected:
        raise InvalidModelConfig(
            f"checkpoint {path}: its weights do not fit its {blob['class']} "
            f"({'missing ' + ', '.join(missing[:6]) if missing else ''}{'; ' if missing and unexpected else ''}"
            f"{'unexpected ' + ', '.join(unexpected[:6]) if unexpected else ''}); it was not written by this "
            "version of `pomdp-bench train`: train the model again."
        )
    model.load_state_dict(state)
    return model
