"""ModelConfig (from a TOML file) + the dataset's dimensions -> a PlanningModel. Composition in one place.

A `ModelKind` is the name a TOML config gives a model (`[model] kind = "null"`), the function that
builds it, and its model and config classes. Everything else reads the table `MODEL_KINDS`: the
`[model]` validation (`training/config.py`), `build_model` and checkpoint loading
(`checkpoint_classes.py`: a checkpoint stores its model and config by class name). A kind of the
suite is its builder function plus one row in `MODEL_KINDS` below; one of your own package is one
call, `register_model_kind("foo", FooConfig, FooModel, build_foo)`, made before the config naming
it is read.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeAlias

from pomdiffuser.autoencoder import AutoencoderConfig
from pomdiffuser.autoregressive import AutoregressiveConfig, AutoregressiveTransformer
from pomdiffuser.components import MEMORIES, PLANNERS, MemoryConfig, NamedTable
from pomdiffuser.diffusion import DiffusionConfig
from pomdiffuser.homogeneous import HomogeneousDiffuser, HomogeneousDiffuserConfig
from pomdiffuser.inverse_dynamics import InverseDynamicsConfig
from pomdiffuser.layers import ActionSpec
from pomdiffuser.model_base import PlanningModel
from pomdiffuser.null_diffuser import NullDiffuser
from pomdiffuser.pomdiffuser import POMDiffuser, POMDiffuserConfig
from pomdp_plan_bench.errors import InvalidModelConfig, InvalidTrainConfig

if TYPE_CHECKING:
    # for the annotations only: training/config.py validates `[model] kind` against MODEL_KINDS,
    # so it imports this module
    from pomdiffuser.training.config import ModelConfig


@dataclasses.dataclass(frozen=True)
class BuildInputs:
    """What a kind's builder gets besides the `[model]` table: the data's sizes and the parts every kind shares."""

    obs_dim: int  # D
    action: ActionSpec
    goal_dim: int  # G
    horizon: int  # H, the current observation included
    diffusion: DiffusionConfig  # [model.diffusion]
    inverse_dynamics: InverseDynamicsConfig | None  # [model.inverse_dynamics]; None: the table is absent
    static_columns: tuple[int, ...]  # copied from the current observation, not planned (the goal key's)


ModelBuilder: TypeAlias = "Callable[[ModelConfig, BuildInputs], PlanningModel]"


@dataclasses.dataclass(frozen=True)
class ModelKind:
    """One model kind: its TOML name, its config and model classes, its builder and the options it takes."""

    name: str  # the value of `[model] kind`
    config: type  # the model's config dataclass, which its checkpoint stores by class name
    model: type[PlanningModel]  # what `build` returns, which its checkpoint names by class name
    build: ModelBuilder
    latent_planning: bool = False  # takes [model.autoencoder]


class ModelKindTable(NamedTable[ModelKind]):
    """The model kinds by TOML name, in the order they were declared."""

    def check(self, kind: ModelKind, held: ModelKind | None) -> None:
        """A kind needs a dataclass config, a PlanningModel class, a free name and a model class name no other has."""
        if not (isinstance(kind.config, type) and dataclasses.is_dataclass(kind.config)):
            raise InvalidModelConfig(
                f"the model kind {kind.name!r} needs a dataclass as its config, got {kind.config!r}."
            )
        if not (isinstance(kind.model, type) and issubclass(kind.model, PlanningModel)):
            raise InvalidModelConfig(
                f"the model kind {kind.name!r} needs a PlanningModel subclass, got {kind.model!r}."
            )
        if held is not None and held != kind:
            raise InvalidModelConfig(
                f"the model kind {kind.name!r} is taken by {held.model.__name__}; "
                f"register {kind.model.__name__} under another name."
            )
        for other in self._by_name.values():
            if other.model is not kind.model and other.model.__name__ == kind.model.__name__:
                raise InvalidModelConfig(
                    f"the model kind {other.name!r} already has a model class named {other.model.__name__}; "
                    "checkpoints store the model by class name, so give each kind's model its own name."
                )

    def names_where(self, takes: Callable[[ModelKind], bool]) -> tuple[str, ...]:
        """The names of the kinds `takes` holds for, e.g. those that take an autoencoder."""
        return tuple(name for name, kind in self._by_name.items() if takes(kind))


def sub_config(cls: type, table: str, values: dict | None) -> Any:
    """cls(**values), with an unknown field reported as a config error naming the table and the key."""
    values = dict(values or {})
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise InvalidTrainConfig(
            f"[{table}] has unknown key(s) {unknown} for {cls.__name__}; expected some of {names}."
        )
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    try:
        return cls(**values)
    except (TypeError, InvalidModelConfig) as e:
        raise InvalidTrainConfig(f"[{table}] is invalid for {cls.__name__}: {e}") from None


# ----- the builders: one per kind ---------------------------------------------------------------
def _build_pomdiffuser(cfg: ModelConfig, inputs: BuildInputs) -> PlanningModel:
    """The memory + diffusion planner; `[model] memory` and `[model.memory_args]` choose its memory."""
    memory = sub_config(MEMORIES.named(cfg.memory).config, "model.memory_args", cfg.memory_args)
    return POMDiffuser(_pomdiffuser_config(cfg, inputs, memory))


def _build_null(cfg: ModelConfig, inputs: BuildInputs) -> PlanningModel:
    """The same planner without memory (`[model] memory` and `[model.memory_args]` are not read)."""
    return NullDiffuser(_pomdiffuser_config(cfg, inputs, memory=None))


def _build_homogeneous(cfg: ModelConfig, inputs: BuildInputs) -> PlanningModel:
    """One Transformer that diffuses context and plan together; `[model.args]` holds its other fields."""
    args = {
        **cfg.args,
        **_shared_fields(cfg, inputs),
        "diffusion": inputs.diffusion,
        "static_columns": inputs.static_columns,
    }
    return HomogeneousDiffuser(sub_config(HomogeneousDiffuserConfig, "model.args", args))


def _build_autoregressive(cfg: ModelConfig, inputs: BuildInputs) -> PlanningModel:
    """A causal Transformer that rolls the plan out step by step; `[model.args]` holds its other fields."""
    args = {**cfg.args, **_shared_fields(cfg, inputs)}
    return AutoregressiveTransformer(sub_config(AutoregressiveConfig, "model.args", args))


def _pomdiffuser_config(cfg: ModelConfig, inputs: BuildInputs, memory: MemoryConfig | None) -> POMDiffuserConfig:
    """The POMDiffuserConfig of a pomdiffuser or null model with the given memory."""
    extra = sub_config(_Extra, "model.args", cfg.args)
    return POMDiffuserConfig(
        obs_dim=inputs.obs_dim,
        action=inputs.action,
        horizon=inputs.horizon,
        goal_dim=inputs.goal_dim,
        memory=memory,
        planner=sub_config(PLANNERS.named(cfg.planner).config, "model.planner_args", cfg.planner_args),
        diffusion=inputs.diffusion,
        inverse_dynamics=inputs.inverse_dynamics,
        inverse_dynamics_weight=cfg.inverse_dynamics_weight,
        autoencoder=sub_config(AutoencoderConfig, "model.autoencoder", _without(cfg.autoencoder, "steps"))
        if cfg.autoencoder is not None
        else None,
        token_dim=extra.token_dim,
        static_columns=inputs.static_columns,
        plan_actions=extra.plan_actions,
    )


def _shared_fields(cfg: ModelConfig, inputs: BuildInputs) -> dict[str, Any]:
    """The fields of a homogeneous or autoregressive config that the data and the `[model]` table set."""
    return dict(
        obs_dim=inputs.obs_dim,
        action=inputs.action,
        horizon=inputs.horizon,
        goal_dim=inputs.goal_dim,
        inverse_dynamics=inputs.inverse_dynamics,
        inverse_dynamics_weight=cfg.inverse_dynamics_weight,
    )


def _without(table: dict, key: str) -> dict:
    """A [model] sub-table less the key the training loop reads (the rest is the part's own config)."""
    return {k: v for k, v in table.items() if k != key}


@dataclasses.dataclass(frozen=True)
class _Extra:
    """[model.args] of a pomdiffuser / null model: POMDiffuserConfig fields not covered by a sub-table."""

    token_dim: int = 64
    plan_actions: bool = False  # diffuse the (Box) actions with the observations and play them (SMNIST)


MODEL_KINDS: ModelKindTable = ModelKindTable(
    "model kind",
    [
        ModelKind("pomdiffuser", POMDiffuserConfig, POMDiffuser, _build_pomdiffuser, latent_planning=True),
        ModelKind("null", POMDiffuserConfig, NullDiffuser, _build_null, latent_planning=True),
        ModelKind("homogeneous", HomogeneousDiffuserConfig, HomogeneousDiffuser, _build_homogeneous),
        ModelKind("autoregressive", AutoregressiveConfig, AutoregressiveTransformer, _build_autoregressive),
    ],
)


def register_model_kind(
    name: str,
    config: type,
    model: type[PlanningModel],
    build: ModelBuilder,
    latent_planning: bool = False,
) -> ModelKind:
    """Make `[model] kind = name` build `build(model_config, inputs)`, a `model` whose config is a `config`."""
    return MODEL_KINDS.register(ModelKind(name, config, model, build, latent_planning))


def build_model(
    cfg: ModelConfig,
    obs_dim: int,
    action: ActionSpec,
    goal_dim: int,
    horizon: int,
    static_columns: tuple[int, ...] = (),
) -> PlanningModel:
    """The model `cfg` names, sized for D = obs_dim, the action spec, G = goal_dim and H = horizon.

    static_columns: observation columns constant until the goal is reached (the goal key's); a
    POMDiffuser, null or homogeneous Diffuser copies them instead of diffusing them (or, planning
    latents, instead of encoding them).
    """
    diffusion = sub_config(DiffusionConfig, "model.diffusion", cfg.diffusion)
    inv = (
        sub_config(InverseDynamicsConfig, "model.inverse_dynamics", _without(cfg.inverse_dynamics, "weight"))
        if cfg.inverse_dynamics is not None
        else None
    )
    inputs = BuildInputs(
        obs_dim=obs_dim,
        action=action,
        goal_dim=goal_dim,
        horizon=horizon,
        diffusion=diffusion,
        inverse_dynamics=inv,
        static_columns=tuple(int(c) for c in static_columns),
    )
    try:
        return MODEL_KINDS.named(cfg.kind).build(cfg, inputs)
    except InvalidModelConfig as e:
        raise InvalidTrainConfig(f"[model] builds an invalid {cfg.kind} model: {e}") from None
