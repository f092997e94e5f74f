"""POMDiffuser: memory encoder + goal token + denoiser + diffusion + inverse dynamics, in one place.

Training (eq. 7): the memory encodes [(o_1, -), ..., (o_L, a_{L-1}), (o_t, a_L)] into tokens h, the
goal observation (if any) becomes one more token, and the denoiser learns ε, x0 or v on the plan
τ^0 = plan_obs (B, H, D), memory and planner jointly. The first plan step is the current
observation, known at planning time: it is inpainted clean during training and sampling and left
out of the loss (Diffuser's state conditioning). Latent planning (section 3.4): with `autoencoder`
set, the plan is diffused as the latents of a pre-trained, frozen `PlanAutoencoder` instead.
Planned actions (`plan_actions`): each plan step's action is diffused beside its observation
(Diffuser's joint state-action trajectory) and played as planned, with no inverse dynamics. A task
whose plan-phase observations do not show what the agent did needs it: SMNIST's plan-phase pixel is
always 0, so a plan of observations holds no image and inverse dynamics can only return the mean
image (docs/results.md measures both).
Static columns (`static_columns`: the maze's goal view, which changes only when the goal is reached,
and a plan-mode episode ends there) are not diffused, nor encoded by a latent plan's autoencoder:
every plan step copies them from the current observation, and the goal token carries them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn

from pomdiffuser.autoencoder import AutoencoderConfig, PlanAutoencoder
from pomdiffuser.batch import TorchBatch, memory_inputs
from pomdiffuser.components import MEMORIES, PLANNERS, MemoryConfig, PlannerConfig
from pomdiffuser.diffusion import DiffusionConfig, GaussianDiffusion
from pomdiffuser.inverse_dynamics import InverseDynamicsConfig
from pomdiffuser.layers import ActionSpec
from pomdiffuser.memory.base import Memory, MemoryTokens
from pomdiffuser.memory.ssm import SSMMemoryConfig
from pomdiffuser.model_base import PlanningModel, SampledPlan, checked_static_columns
from pomdiffuser.planner.denoiser import TransformerDenoiserConfig
from pomdp_plan_bench.errors import InvalidModelConfig


@dataclass(frozen=True)
class POMDiffuserConfig:
    obs_dim: int  # D
    action: ActionSpec
    horizon: int  # H, plan length including the current observation
    goal_dim: int = 0  # G; 0 = no goal token
    memory: MemoryConfig | None = SSMMemoryConfig()  # None: the null Diffuser (no memory)
    planner: PlannerConfig = TransformerDenoiserConfig()
    diffusion: DiffusionConfig = DiffusionConfig()
    inverse_dynamics: InverseDynamicsConfig | None = InverseDynamicsConfig()
    inverse_dynamics_weight: float = 1.0
    autoencoder: AutoencoderConfig | None = None  # set: latent-level planning
    token_dim: int = 64  # width of the current-obs / goal tokens when memory is None
    # Observation columns that do not change before the goal is reached (the maze's `goal` view): the
    # plan diffuses the other columns only and copies these from the current observation. Diffused,
    # they were noise to fit (in the data a new goal is drawn every ~13 steps, at random), and an
    # overfit null Diffuser's DDPM plans reached the goal 0-2 times in 8 (6-7 copied; measured).
    static_columns: tuple[int, ...] = ()
    # Diffuse each step's (Box) action with its observation and play the plan's own actions (see the
    # module docstring); the plan's last `action.n` columns are the actions, standardized.
    plan_actions: bool = False


def build_memory(obs_dim: int, action: ActionSpec, config: MemoryConfig) -> Memory:
    """The memory encoder a config names (its component in `pomdiffuser.components.MEMORIES`)."""
    return MEMORIES.for_config(config).module(obs_dim, action, config)


def build_planner(plan_dim: int, memory_dim: int, config: PlannerConfig) -> nn.Module:
    """The denoiser a config names (its component in `pomdiffuser.components.PLANNERS`)."""
    return PLANNERS.for_config(config).module(plan_dim, memory_dim, config)


class POMDiffuser(PlanningModel):
    """The heterogeneous memory + diffusion planner (RNN-, SSM- or Transformer-POMDiffuser).

    Goal conditioning: the goal observation is embedded by a linear layer into one extra memory
    token, always attended to; the planner then treats "where to go" like any remembered fact.
    """

    def __init__(self, config: POMDiffuserConfig) -> None:
        super().__init__()
        if config.horizon < 2:
            raise InvalidModelConfig(
                f"horizon must be >= 2 (the current observation and one step), got {config.horizon}."
            )
        self.config = config
        self._init_common(config.obs_dim, config.action, config.inverse_dynamics, config.goal_dim)
        static = checked_static_columns(config.static_columns, config.obs_dim)
        # the diffused (or, latent, encoded) columns, as a buffer so that it follows .to(device); not in the state_dict
        keep = [c for c in range(config.obs_dim) if c not in set(static)]
        self.register_buffer("plan_columns", torch.tensor(keep, dtype=torch.long), persistent=False)
        self.memory = build_memory(config.obs_dim, config.action, config.memory) if config.memory else None
        e = self.memory.d_model if self.memory is not None else config.token_dim
        # without memory the current observation is the only thing the planner sees besides the goal
        self.current_token = nn.Linear(config.obs_dim, e) if self.memory is None else None
        self.goal_token = nn.Linear(config.goal_dim, e) if config.goal_dim > 0 else None
        self.autoencoder: PlanAutoencoder | None
        if config.autoencoder is not None:
            self.autoencoder = PlanAutoencoder(len(keep), config.autoencoder)
            self.plan_len = self.autoencoder.latent_length(config.horizon)
            self.plan_dim = config.autoencoder.latent_dim
            # Rombach et al.'s scale factor: set by fit_latent_scale after the autoencoder is trained
            self.register_buffer("latent_scale", torch.ones(()))
        else:
            self.autoencoder = None
            self.plan_len, self.plan_dim = config.horizon, len(keep)
        self.n_planned_obs = len(keep)  # the plan's observation columns; the actions (if planned) follow
        if config.plan_actions:
            self._check_planned_actions()
            self.plan_dim += config.action.n
        self.planner = build_planner(self.plan_dim, e, config.planner)
        # a planner that reads each memory token's step (`memory_ago`) declares it: the Transformer
        # denoiser's time codes (time_period); it needs a memory that declares one token per step
        self.planner_reads_token_steps = bool(getattr(self.planner, "reads_token_steps", False))
        if self.planner_reads_token_steps and not (self.memory is not None and self.memory.tokens_per_step):
            raise InvalidModelConfig(
                "[model.planner_args] time_period needs a memory with one token per step: the Transformer memory "
                '(memory = "transformer"), or the GRU or SSM memory with [model.memory_args] step_tokens = true; '
                f"got memory {type(self.memory).__name__ if self.memory is not None else None}."
            )
        self.diffusion = GaussianDiffusion(config.diffusion)

    def _check_planned_actions(self) -> None:
        cfg = self.config
        if cfg.action.discrete or cfg.autoencoder is not None or cfg.inverse_dynamics is not None:
            raise InvalidModelConfig(
                "plan_actions needs Box actions, an observation-space plan and no inverse dynamics (the plan's "
                f"actions are played); got {'discrete' if cfg.action.discrete else 'Box'} actions, "
                f"autoencoder {'set' if cfg.autoencoder is not None else 'unset'}, inverse dynamics "
                f"{'on' if cfg.inverse_dynamics is not None else 'off'} (remove [model.inverse_dynamics])."
            )
        self._init_planned_actions(cfg.action.n)

    @property
    def latent(self) -> bool:
        return self.autoencoder is not None

    # ----- memory -------------------------------------------------------------------------------
    def encode_memory(
        self, context_obs: torch.Tensor, context_actions: torch.Tensor, mask: torch.Tensor, current_obs: torch.Tensor
    ) -> MemoryTokens:
        """Memory tokens of a context window plus the current observation (goal not yet added)."""
        if self.memory is None:
            assert self.current_token is not None  # built exactly when there is no memory
            tok = self.current_token(self.normalize(current_obs))[:, None]
            return MemoryTokens(tok, torch.ones(tok.shape[:2], dtype=torch.bool, device=tok.device))
        m = memory_inputs(self.normalize(context_obs), context_actions, mask, self.normalize(current_obs))
        return self.memory(m.obs, m.prev_actions, m.mask)

    def belief_prefill(
        self, context_obs: torch.Tensor, context_actions: torch.Tensor, mask: torch.Tensor, current_obs: torch.Tensor
    ) -> tuple[MemoryTokens, Any]:
        """A memory that can step (`Memory.can_step`): tokens and state after the context, to continue with `belief_step`."""
        m = memory_inputs(self.normalize(context_obs), context_actions, mask, self.normalize(current_obs))
        return self._stepping_memory().prefill(m.obs, m.prev_actions, m.mask)

    def belief_step(
        self, obs_t: torch.Tensor, prev_action: torch.Tensor | None, state: Any
    ) -> tuple[MemoryTokens, Any]:
        """A memory that can step: the O(1) belief update with a new (raw) observation and the action before it."""
        return self._stepping_memory().step(self.normalize(obs_t), prev_action, state)

    def _stepping_memory(self) -> Memory:
        """The memory to prefill and step (its own `prefill` and `step` refuse it where it cannot step)."""
        if self.memory is None:
            raise InvalidModelConfig(
                "this model has no memory (the null Diffuser): there is no belief state to step; call plan()."
            )
        return self.memory

    def with_goal(self, tokens: MemoryTokens, goal: torch.Tensor | None) -> MemoryTokens:
        """The planner's conditioning: the memory tokens, then the goal token (if the model has one)."""
        if self.goal_token is None:
            return tokens
        if goal is None:
            raise InvalidModelConfig(
                f"this model is goal-conditioned (goal_dim = {self.config.goal_dim}): plan() needs the goal."
            )
        return tokens.append(self.goal_token(self.normalize_goal(goal))[:, None])

    # ----- plan representation ------------------------------------------------------------------
    def to_plan_space(self, plan_obs: torch.Tensor, plan_actions: torch.Tensor | None = None) -> torch.Tensor:
        """Raw observations (B, H, D) -> what is diffused (normalized non-static obs columns, or scaled
        latents), with the standardized actions (B, H, A) after them when the model plans actions."""
        x = self.normalize(plan_obs)[..., self.plan_columns]  # every column where none is static
        if self.autoencoder is not None:
            with torch.no_grad():
                x = self.autoencoder.encode(x) * self.latent_scale
        if plan_actions is not None:
            a = plan_actions.reshape(*plan_actions.shape[:2], self.config.action.n).to(x.dtype)
            x = torch.cat([x, (a - self.action_mean) / self.action_std], dim=-1)
        return x

    def split_plan(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """A plan-space sample -> (its observation part, its raw actions (B, H, A) or None)."""
        if not self.config.plan_actions:
            return x, None
        n = self.n_planned_obs
        return x[..., :n], x[..., n:] * self.action_std + self.action_mean

    def from_plan_space(self, x: torch.Tensor, current_obs: torch.Tensor | None = None) -> torch.Tensor:
        """What is diffused -> raw observations (B, H, D); static columns come from `current_obs` (B, D)."""
        if self.autoencoder is not None:
            x = self.autoencoder.decode(x / self.latent_scale)
        if self.config.static_columns:
            if current_obs is None:
                raise InvalidModelConfig(
                    "this model has static_columns: from_plan_space needs the current observation."
                )
            full = self.normalize(current_obs)[:, None].expand(-1, x.shape[1], -1).clone()
            full[..., self.plan_columns] = x
            x = full
        return self.unnormalize(x)

    @torch.no_grad()
    def fit_latent_scale(self, plan_obs: torch.Tensor) -> float:
        """Set the latent scale to 1 / std of the latents of `plan_obs`, so they diffuse at unit variance."""
        z = self._latent_autoencoder().encode(self.normalize(plan_obs)[..., self.plan_columns])
        self.latent_scale.fill_(1.0 / float(z.std().clamp_min(1e-6)))
        return float(self.latent_scale)

    def autoencoder_loss(self, batch: TorchBatch) -> torch.Tensor:
        """Stage 1 of latent planning: reconstruction loss of the plan autoencoder."""
        return self._latent_autoencoder().loss(self.normalize(batch.plan_obs)[..., self.plan_columns])

    def _latent_autoencoder(self) -> PlanAutoencoder:
        """The plan autoencoder of latent planning, refused for an observation-space model."""
        if self.autoencoder is None:
            raise InvalidModelConfig(
                "this model plans in observation space: it has no plan autoencoder (its config's autoencoder is None)."
            )
        return self.autoencoder

    def _plan_range(self) -> tuple[torch.Tensor, torch.Tensor] | None:
        """The training observations' (and planned actions') range in plan space (normalized, planned
        columns); None for latents."""
        if self.latent:
            return None
        bounds = self.normalized_range()
        if bounds is None and not self.config.plan_actions:
            return None
        inf = torch.full((self.config.obs_dim,), math.inf, device=self.device)
        low, high = bounds if bounds is not None else (-inf, inf)  # unset: the observations unclamped
        low, high = low[self.plan_columns], high[self.plan_columns]
        if self.config.plan_actions:
            low = torch.cat([low, (self.action_low - self.action_mean) / self.action_std])
            high = torch.cat([high, (self.action_high - self.action_mean) / self.action_std])
        return low, high

    def _known(self, current_obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor] | None:
        """Inpainting (mask, values) in plan space: step 0 is the current observation (observation-space
        plans only); a mask per step, or per entry where the step's action is planned beside it."""
        if self.latent:
            return None
        b, n = current_obs.shape[0], self.n_planned_obs
        values = torch.zeros(b, self.plan_len, self.plan_dim, device=current_obs.device)
        values[:, 0, :n] = self.to_plan_space(current_obs[:, None])[:, 0]
        if not self.config.plan_actions:
            mask = torch.zeros(b, self.plan_len, dtype=torch.bool, device=current_obs.device)
            mask[:, 0] = True
            return mask, values
        mask = torch.zeros(b, self.plan_len, self.plan_dim, dtype=torch.bool, device=current_obs.device)
        mask[:, 0, :n] = True  # the current observation; the action taken there is planned
        return mask, values

    def _denoise(self, x: torch.Tensor, k: torch.Tensor, cond: MemoryTokens) -> torch.Tensor:
        """The planner's prediction for the noisy plan x at step k, given its conditioning tokens."""
        if self.planner_reads_token_steps:
            return self.planner(x, k, cond.tokens, cond.mask, memory_ago=cond.ago)
        return self.planner(x, k, cond.tokens, cond.mask)

    # ----- training -----------------------------------------------------------------------------
    def loss_terms(self, batch: TorchBatch, generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        current = batch.plan_obs[:, 0]
        memory_tokens = self.encode_memory(batch.context_obs, batch.context_actions, batch.mask, current)
        tokens = self.with_goal(memory_tokens, batch.goal)
        x0 = self.to_plan_space(batch.plan_obs, batch.plan_actions if self.config.plan_actions else None)
        known = self._known(current)
        weight = (~known[0]).float() if known is not None else None
        if self.config.plan_actions and batch.plan_mask is not None and weight is not None:
            weight[..., self.n_planned_obs :] *= batch.plan_mask[..., None].to(weight.dtype)  # undefined actions

        def denoiser(x: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
            return self._denoise(x, k, tokens)

        terms = {
            "diffusion": self.diffusion.training_loss(denoiser, x0, weight=weight, known=known, generator=generator)
        }
        terms.update(self.inverse_dynamics_terms(batch))
        return terms

    # ----- planning -----------------------------------------------------------------------------
    @torch.no_grad()
    def plan_with_memory(
        self,
        tokens: MemoryTokens,
        current_obs: torch.Tensor,
        goal: torch.Tensor | None = None,
        *,
        method: str = "ddim",
        steps: int | None = None,
        eta: float = 0.0,
        temperature: float = 1.0,
        generator: torch.Generator | None = None,
    ) -> SampledPlan:
        """Sample a plan given memory tokens (e.g. from `belief_step`) and the current observation."""
        cond = self.with_goal(tokens, goal)
        b = current_obs.shape[0]

        def denoiser(x: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
            return self._denoise(x, k, cond)

        x = self.diffusion.sample(
            denoiser,
            (b, self.plan_len, self.plan_dim),
            device=current_obs.device,
            method=method,
            steps=steps,
            eta=eta,
            temperature=temperature,
            known=self._known(current_obs),
            generator=generator,
            x0_range=self._plan_range(),
        )
        planned_obs, planned_actions = self.split_plan(x)
        obs = self.from_plan_space(planned_obs, current_obs)
        return SampledPlan(obs=obs, actions=planned_actions if planned_actions is not None else self.actions_for(obs))

    @torch.no_grad()
    def plan(
        self,
        context_obs: torch.Tensor,
        context_actions: torch.Tensor,
        mask: torch.Tensor,
        current_obs: torch.Tensor,
        goal: torch.Tensor | None = None,
        **sampling: Any,
    ) -> SampledPlan:
        """Sample a plan (B, H, D) and its actions from a context window, the current obs and the goal.

        `sampling`: method ("ddim" | "ddpm"), steps, eta, temperature, generator (see GaussianDiffusion.sample).
        """
        tokens = self.encode_memory(context_obs, context_actions, mask, current_obs)
        return self.plan_with_memory(tokens, current_obs, goal, **sampling)
