"""ModelConfig (from a TOML file) + the dataset's dimensions -> a PlanningModel. Composition in one place."""

from __future__ import annotations

import dataclasses
from typing import Any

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
from pomdiffuser.training.config import ModelConfig
from pomdp_plan_bench.errors import InvalidModelConfig, InvalidTrainConfig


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


def build_model(
    cfg: ModelConfig,
    obs_dim: int,
    action: ActionSpec,
    goal_dim: int,
    horizon: int,
    static_columns: tuple[int, ...] = (),
    goal_columns: tuple[int, ...] = (),
) -> PlanningModel:
    """The model `cfg` names, sized for D = obs_dim, the action spec, G = goal_dim and H = horizon.

    static_columns: observation columns constant within an episode (the goal key's); a POMDiffuser,
    null or homogeneous Diffuser copies them instead of diffusing them when `cfg.static_goal` is set.
    goal_columns: the columns that equal the goal vector on the goal cell, which `cfg.inpaint_goal` fixes
    at the plan's last step.
    """
    diffusion = sub_config(DiffusionConfig, "model.diffusion", cfg.diffusion)
    inv = (
        sub_config(InverseDynamicsConfig, "model.inverse_dynamics", cfg.inverse_dynamics)
        if cfg.use_inverse_dynamics
        else None
    )
    static_goal_columns = tuple(int(c) for c in static_columns) if cfg.static_goal and cfg.autoencoder is None else ()
    if cfg.inpaint_goal and not goal_columns:
        raise InvalidTrainConfig(
            "[model] inpaint_goal = true, but no observation columns equal the goal on the goal cell "
            "(it needs [data] goal = 'dataset' and a goal key as wide as the other keys, as the maze has)."
        )
    try:
        if cfg.kind in ("pomdiffuser", "null"):
            memory = (
                sub_config(MEMORIES.named(cfg.memory).config, "model.memory_args", cfg.memory_args)
                if cfg.kind == "pomdiffuser"
                else None
            )
            extra = sub_config(_Extra, "model.args", cfg.args)
            config = POMDiffuserConfig(
                obs_dim=obs_dim,
                action=action,
                horizon=horizon,
                goal_dim=goal_dim,
                memory=memory,
                planner=sub_config(PLANNERS.named(cfg.planner).config, "model.planner_args", cfg.planner_args),
                diffusion=diffusion,
                inverse_dynamics=inv,
                inverse_dynamics_weight=cfg.inverse_dynamics_weight,
                autoencoder=sub_config(AutoencoderConfig, "model.autoencoder", cfg.autoencoder)
                if cfg.autoencoder is not None
                else None,
                token_dim=extra.token_dim,
                static_columns=static_goal_columns,
                goal_inpaint_columns=tuple(int(c) for c in goal_columns) if cfg.inpaint_goal else (),
                belief_loss_weight=extra.belief_loss_weight,
                belief_queries=extra.belief_queries,
                belief_token_radius=extra.belief_token_radius,
                plan_actions=extra.plan_actions,
            )
            return POMDiffuser(config) if cfg.kind == "pomdiffuser" else NullDiffuser(config)
        common = dict(
            obs_dim=obs_dim,
            action=action,
            horizon=horizon,
            goal_dim=goal_dim,
            inverse_dynamics=inv,
            inverse_dynamics_weight=cfg.inverse_dynamics_weight,
        )
        if cfg.kind == "homogeneous":
            args = {**cfg.args, **common, "diffusion": diffusion, "static_columns": static_goal_columns}
            return HomogeneousDiffuser(sub_config(HomogeneousDiffuserConfig, "model.args", args))
        args = {**cfg.args, **common}
        return AutoregressiveTransformer(sub_config(AutoregressiveConfig, "model.args", args))
    except InvalidModelConfig as e:
        raise InvalidTrainConfig(f"[model] builds an invalid {cfg.kind} model: {e}") from None


@dataclasses.dataclass(frozen=True)
class _Extra:
    """[model.args] of a pomdiffuser / null model: POMDiffuserConfig fields not covered by a sub-table."""

    token_dim: int = 64
    belief_loss_weight: float = 0.0  # the auxiliary belief loss (pomdiffuser/belief_readout.py); needs odometry
    belief_queries: int = 16
    belief_token_radius: int = 0  # > 0: the readout's features at offsets within it are planner tokens
    plan_actions: bool = False  # diffuse the (Box) actions with the observations and play them (SMNIST)
