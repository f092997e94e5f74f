"""What every planner of the family shares: the observation normalizer, inverse dynamics, the
`loss(batch)` / `plan(...)` interface, the `SampledPlan` record and writing checkpoints (state_dict + config;
`pomdiffuser.checkpoint_classes.load_checkpoint` reads them)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn

from pomdiffuser.batch import TorchBatch
from pomdiffuser.config_io import config_to_dict
from pomdiffuser.inverse_dynamics import InverseDynamics, InverseDynamicsConfig
from pomdiffuser.layers import ActionSpec
from pomdp_plan_bench.errors import InvalidModelConfig
from pomdp_plan_bench.fileio import atomic_path


@dataclass(frozen=True)
class SampledPlan:
    """A batch of sampled plans in torch: observation trajectories and the actions read off them."""

    obs: torch.Tensor  # (B, H, D), in observation units (de-normalized)
    actions: torch.Tensor | None  # (B, H) int64 or (B, H, A) float32; None without inverse dynamics


class PlanningModel(nn.Module):
    """Base class: `loss_terms(batch) -> dict`, `loss(batch) -> scalar`, `plan(...) -> SampledPlan`.

    Observations and goals are normalized inside the model ((o - mean) / std, buffers set by
    `set_normalizer` / `set_goal_normalizer`, identity by default) so callers always pass raw
    observations and raw goals.
    """

    config: Any
    # Whether the model plans its (Box) actions itself: set by `_init_planned_actions`; the trainer
    # then gives it the training actions' statistics (`set_action_stats`).
    plans_actions: bool = False

    @property
    def latent(self) -> bool:
        """Whether it diffuses the latents of a plan `autoencoder` (trained first, for `[model.autoencoder]
        steps`, by `autoencoder_loss`) instead of observations; default no."""
        return False

    def _init_common(
        self, obs_dim: int, action: ActionSpec, inverse_dynamics: InverseDynamicsConfig | None, goal_dim: int = 0
    ) -> None:
        self.register_buffer("obs_mean", torch.zeros(obs_dim))
        self.register_buffer("obs_std", torch.ones(obs_dim))
        # The goal token is a Linear of the goal: raw 0..255 maze views swamp the attention and the
        # denoiser learns nothing (diffusion loss stuck at 1), so the goal is standardized here too.
        self.register_buffer("goal_mean", torch.zeros(goal_dim))
        self.register_buffer("goal_std", torch.ones(goal_dim))
        # per-dimension range of the training observations (raw units) that sampled plans are kept in
        self.register_buffer("obs_low", torch.full((obs_dim,), -math.inf))
        self.register_buffer("obs_high", torch.full((obs_dim,), math.inf))
        self.inverse_dynamics = InverseDynamics(obs_dim, action, inverse_dynamics) if inverse_dynamics else None

    @property
    def device(self) -> torch.device:
        return self.obs_mean.device

    def set_normalizer(self, mean: torch.Tensor, std: torch.Tensor, min_std: float = 1e-6) -> None:
        """Per-dimension observation statistics (e.g. from the training set)."""
        self.obs_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.obs_std.copy_(torch.as_tensor(std, dtype=torch.float32).clamp_min(min_std))

    def set_goal_normalizer(self, mean: torch.Tensor, std: torch.Tensor, min_std: float = 1e-6) -> None:
        """Per-dimension goal statistics (e.g. those of the goal's columns in the training set)."""
        self.goal_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.goal_std.copy_(torch.as_tensor(std, dtype=torch.float32).clamp_min(min_std))

    def _init_planned_actions(self, n: int) -> None:
        """Buffers of a model that plans its (Box) actions itself: their training mean, std and range."""
        self.plans_actions = True
        self.register_buffer("action_mean", torch.zeros(n))
        self.register_buffer("action_std", torch.ones(n))
        self.register_buffer("action_low", torch.full((n,), -math.inf))
        self.register_buffer("action_high", torch.full((n,), math.inf))

    def set_action_stats(self, actions: torch.Tensor, min_std: float = 1e-6) -> None:
        """Standardize planned actions by the training actions (N, A): their mean, std and range."""
        a = torch.as_tensor(actions, dtype=torch.float32).reshape(-1, self.action_mean.shape[0])
        self.action_mean.copy_(a.mean(0))
        self.action_std.copy_(a.std(0).clamp_min(min_std))
        self.action_low.copy_(a.min(0).values)
        self.action_high.copy_(a.max(0).values)

    def set_obs_range(self, low: torch.Tensor, high: torch.Tensor) -> None:
        """Per-dimension min and max of the training observations (raw units); plans are clamped to them."""
        self.obs_low.copy_(torch.as_tensor(low, dtype=torch.float32))
        self.obs_high.copy_(torch.as_tensor(high, dtype=torch.float32))

    def normalized_range(self) -> tuple[torch.Tensor, torch.Tensor] | None:
        """The training observations' range (low, high) (D,) in normalized units; None until it is set."""
        if not bool(torch.isfinite(self.obs_low).all() and torch.isfinite(self.obs_high).all()):
            return None
        return self.normalize(self.obs_low), self.normalize(self.obs_high)

    def normalize_goal(self, goal: torch.Tensor) -> torch.Tensor:
        return (goal - self.goal_mean) / self.goal_std

    def normalize(self, obs: torch.Tensor) -> torch.Tensor:
        return (obs - self.obs_mean) / self.obs_std

    def unnormalize(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.obs_std + self.obs_mean

    def loss_terms(self, batch: TorchBatch, generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        """The named loss terms of one batch; `generator` draws the diffusion step and noise."""
        raise NotImplementedError

    def loss(self, batch: TorchBatch) -> torch.Tensor:
        """The training objective on one batch: the sum of `loss_terms` (weights are in the config)."""
        return sum(self.loss_terms(batch).values())

    def inverse_dynamics_terms(self, batch: TorchBatch) -> dict[str, torch.Tensor]:
        """The weighted inverse-dynamics loss term, or none for a model without inverse dynamics."""
        if self.inverse_dynamics is None:
            return {}
        # trained on clean expert plans, as Decision Diffuser does; it shares no weights with the planner
        loss = self.inverse_dynamics.loss(self.normalize(batch.plan_obs), batch.plan_actions, batch.plan_mask)
        return {"inverse_dynamics": self.config.inverse_dynamics_weight * loss}

    def actions_for(self, plan_obs: torch.Tensor) -> torch.Tensor | None:
        """Actions of a (raw) planned observation trajectory, or None without inverse dynamics."""
        if self.inverse_dynamics is None:
            return None
        return self.inverse_dynamics.predict(self.normalize(plan_obs))

    def plan_batch(self, batch: TorchBatch, **sampling: Any) -> SampledPlan:
        """`plan` on the context, current observation and goal of a training-style batch."""
        return self.plan(
            batch.context_obs, batch.context_actions, batch.mask, batch.plan_obs[:, 0], batch.goal, **sampling
        )

    def plan(self, *args: Any, **kwargs: Any) -> SampledPlan:
        raise NotImplementedError


def checked_static_columns(columns: tuple[int, ...], obs_dim: int) -> list[int]:
    """The sorted static columns of a D = obs_dim observation; InvalidModelConfig unless distinct, in range, not all."""
    static = sorted(set(columns))
    if len(static) != len(columns) or (static and not (0 <= static[0] and static[-1] < obs_dim)):
        raise InvalidModelConfig(f"static_columns {columns} must be distinct columns in [0, {obs_dim}).")
    if len(static) >= obs_dim:
        raise InvalidModelConfig(f"static_columns cover all {obs_dim} columns: nothing would be planned.")
    return static


def save_checkpoint(model: PlanningModel, path: str | os.PathLike) -> None:
    """Write {class, config, state_dict} to `path` (via a temporary file, then rename)."""
    with atomic_path(path) as tmp:
        torch.save(
            {"class": type(model).__name__, "config": config_to_dict(model.config), "state_dict": model.state_dict()},
            tmp,
        )
