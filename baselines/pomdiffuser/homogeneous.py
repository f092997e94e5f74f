"""The homogeneous Diffuser: one Transformer denoises [context ; plan] together (section 3.2).

The context is part of the denoising target but inpainted clean at every step (τ^k_{1:t} ← τ^0_{1:t}),
and the loss is masked to the unknown plan steps. Self-attention over L + H tokens costs
O((L + H)²), the complexity POMDiffuser's separate memory avoids. As in POMDiffuser, static columns
(the maze's goal view) of the plan steps are copied from the current observation (inpainted, out
of the loss) and every x̂_0 is clamped to the training observations' range.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from torch import nn

from pomdiffuser.batch import TorchBatch, prev_action_valid
from pomdiffuser.diffusion import DiffusionConfig, GaussianDiffusion
from pomdiffuser.inverse_dynamics import InverseDynamicsConfig
from pomdiffuser.layers import (
    ActionEmbedding,
    ActionSpec,
    StepEmbedding,
    sinusoidal_embedding,
)
from pomdiffuser.model_base import PlanningModel, SampledPlan, checked_static_columns


@dataclass(frozen=True)
class HomogeneousDiffuserConfig:
    obs_dim: int
    action: ActionSpec
    horizon: int
    goal_dim: int = 0
    max_context: int | None = None  # keep only the last N context steps (None: all)
    d_model: int = 64
    num_layers: int = 2
    num_heads: int = 4
    diffusion: DiffusionConfig = DiffusionConfig()
    inverse_dynamics: InverseDynamicsConfig | None = InverseDynamicsConfig()
    inverse_dynamics_weight: float = 1.0
    # observation columns constant until the goal is reached (POMDiffuserConfig.static_columns)
    static_columns: tuple[int, ...] = ()


class HomogeneousDiffuser(PlanningModel):
    """ε̂ over the whole sequence [o_1..o_L, o_t..o_{t+H-1}]; known steps carry their action a_{t-1}.

    Token i = MLP([x^k_i, p_i, k]) + emb(a_{i-1}) + emb(known); positions count from the current
    step (context negative). The goal, if any, is one more always-visible token. Padded context
    steps are masked out of the attention keys.
    """

    def __init__(self, config: HomogeneousDiffuserConfig) -> None:
        super().__init__()
        self.config = config
        self._init_common(config.obs_dim, config.action, config.inverse_dynamics, config.goal_dim)
        is_static = torch.zeros(config.obs_dim, dtype=torch.bool)
        is_static[checked_static_columns(config.static_columns, config.obs_dim)] = True
        self.register_buffer("static_mask", is_static, persistent=False)  # (D,); follows .to(device)
        e = config.d_model
        self.step_emb = StepEmbedding(e)
        self.inp = nn.Sequential(nn.Linear(config.obs_dim + 2 * e, 2 * e), nn.Mish(), nn.Linear(2 * e, e))
        self.act = ActionEmbedding(config.action, e)
        self.known_emb = nn.Embedding(2, e)
        self.goal_token = nn.Linear(config.goal_dim, e) if config.goal_dim > 0 else None
        layer = nn.TransformerEncoderLayer(
            e,
            config.num_heads,
            dim_feedforward=4 * e,
            dropout=0.0,
            activation="gelu",
            batch_first=True,
            norm_first=True,
        )
        self.encoder = nn.TransformerEncoder(layer, config.num_layers, enable_nested_tensor=False)
        self.out = nn.Sequential(nn.LayerNorm(e), nn.Linear(e, config.obs_dim))
        self.diffusion = GaussianDiffusion(config.diffusion)

    def _window(
        self, context_obs: torch.Tensor, context_actions: torch.Tensor, mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        n = self.config.max_context
        if n is not None:
            context_obs, context_actions, mask = context_obs[:, -n:], context_actions[:, -n:], mask[:, -n:]
        return context_obs, context_actions, mask

    def _conditioning(
        self, context_obs: torch.Tensor, context_actions: torch.Tensor, mask: torch.Tensor, current_obs: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        """Everything about the sequence that does not depend on the noisy values."""
        b, l = mask.shape
        h, d = self.config.horizon, self.config.obs_dim
        dev = mask.device
        known_step = torch.zeros(b, l + h, dtype=torch.bool, device=dev)
        known_step[:, : l + 1] = True  # the context and the current observation
        # per entry: the known steps, and the static columns of every plan step
        known = known_step[..., None] | self.static_mask
        values = torch.zeros(b, l + h, d, device=dev)
        values[:, :l] = self.normalize(context_obs) * mask[..., None]
        values[:, l:] = self.normalize(current_obs)[:, None]  # plan steps: only their static columns are read
        valid = torch.cat([mask, torch.ones(b, h, dtype=torch.bool, device=dev)], dim=1)
        prev = torch.cat([torch.zeros_like(context_actions[:, :1]), context_actions], dim=1)  # a_{i-1} for i <= L
        prev_valid = prev_action_valid(torch.cat([mask, torch.ones(b, 1, dtype=torch.bool, device=dev)], dim=1))
        cond = self.act(prev, prev_valid)  # (B, L+1, E)
        cond = torch.cat([cond, self.act.none.expand(b, h - 1, -1)], dim=1)
        cond = cond + self.known_emb(known_step.long())
        return {"known": known, "values": values, "valid": valid, "cond": cond}

    def _denoise(
        self, x: torch.Tensor, k: torch.Tensor, c: dict[str, torch.Tensor], goal: torch.Tensor | None
    ) -> torch.Tensor:
        b, t, _ = x.shape
        l = t - self.config.horizon
        pos = sinusoidal_embedding(torch.arange(t, device=x.device) - l, self.config.d_model)[None].expand(b, t, -1)
        kk = self.step_emb(k)[:, None].expand(b, t, -1)
        z = self.inp(torch.cat([x, pos, kk], dim=-1)) + c["cond"]
        pad = ~c["valid"]
        if self.goal_token is not None:
            z = torch.cat([self.goal_token(self.normalize_goal(goal))[:, None], z], dim=1)
            pad = torch.cat([torch.zeros_like(pad[:, :1]), pad], dim=1)
        out = self.out(self.encoder(z, src_key_padding_mask=pad))
        return out[:, -t:]

    def loss_terms(self, batch: TorchBatch, generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        ctx_obs, ctx_act, mask = self._window(batch.context_obs, batch.context_actions, batch.mask)
        c = self._conditioning(ctx_obs, ctx_act, mask, batch.plan_obs[:, 0])
        l = mask.shape[1]
        x0 = c["values"].clone()
        x0[:, l:] = self.normalize(batch.plan_obs)
        weight = (~c["known"]).float()  # only the plan steps after the current one, their non-static columns
        goal = batch.goal if self.goal_token is not None else None
        terms = {
            "diffusion": self.diffusion.training_loss(
                lambda x, k: self._denoise(x, k, c, goal),
                x0,
                weight=weight,
                known=(c["known"], c["values"]),
                generator=generator,
            )
        }
        terms.update(self.inverse_dynamics_terms(batch))
        return terms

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
        """Sample the plan part of the sequence with the context inpainted (sampling options as POMDiffuser.plan)."""
        ctx_obs, ctx_act, mask = self._window(context_obs, context_actions, mask)
        c = self._conditioning(ctx_obs, ctx_act, mask, current_obs)
        b, t = c["known"].shape[:2]
        goal = goal if self.goal_token is not None else None
        x = self.diffusion.sample(
            lambda x, k: self._denoise(x, k, c, goal),
            (b, t, self.config.obs_dim),
            device=current_obs.device,
            known=(c["known"], c["values"]),
            x0_range=self.normalized_range(),
            **sampling,
        )
        obs = self.unnormalize(x[:, t - self.config.horizon :])
        return SampledPlan(obs=obs, actions=self.actions_for(obs))
