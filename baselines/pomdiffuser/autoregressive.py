"""The autoregressive Transformer baseline: next-observation prediction, teacher-forced in training,
rolled out one step at a time at inference (where its errors compound, section 5.2)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from pomdiffuser.batch import TorchBatch, prev_action_valid
from pomdiffuser.inverse_dynamics import InverseDynamicsConfig
from pomdiffuser.layers import (
    ActionEmbedding,
    ActionSpec,
    attention_block_mask,
    sinusoidal_embedding,
)
from pomdiffuser.model_base import PlanningModel, SampledPlan


@dataclass(frozen=True)
class AutoregressiveConfig:
    obs_dim: int
    action: ActionSpec
    horizon: int
    goal_dim: int = 0
    max_context: int | None = None  # keep only the last N context steps (None: all)
    d_model: int = 64
    num_layers: int = 2
    num_heads: int = 4
    inverse_dynamics: InverseDynamicsConfig | None = InverseDynamicsConfig()
    inverse_dynamics_weight: float = 1.0


class AutoregressiveTransformer(PlanningModel):
    """A causal (GPT-style) Transformer over [goal ; o_1..o_L ; o_t, ô_{t+1}, ...] predicting o_{i+1} at i.

    Context steps carry their previous action; plan steps do not (their actions are unknown while
    rolling out), in training as at inference. The goal, if any, is the first token.
    """

    def __init__(self, config: AutoregressiveConfig) -> None:
        super().__init__()
        self.config = config
        self._init_common(config.obs_dim, config.action, config.inverse_dynamics, config.goal_dim)
        e = config.d_model
        self.inp = nn.Sequential(nn.Linear(config.obs_dim, e), nn.GELU(), nn.Linear(e, e))
        self.act = ActionEmbedding(config.action, e)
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

    def _next_obs(
        self,
        context_obs: torch.Tensor,
        context_actions: torch.Tensor,
        mask: torch.Tensor,
        plan_obs: torch.Tensor,
        goal: torch.Tensor | None,
    ) -> torch.Tensor:
        """Normalized predictions of o_{t+1..t+P} from the P plan steps so far (B, P, D); inputs normalized."""
        n = self.config.max_context
        if n is not None:
            context_obs, context_actions, mask = context_obs[:, -n:], context_actions[:, -n:], mask[:, -n:]
        b, l = mask.shape
        p = plan_obs.shape[1]
        dev = mask.device
        obs = torch.cat([context_obs, plan_obs], dim=1)
        valid = torch.cat([mask, torch.ones(b, p, dtype=torch.bool, device=dev)], dim=1)
        prev = torch.cat([torch.zeros_like(context_actions[:, :1]), context_actions], dim=1)
        prev_valid = prev_action_valid(valid[:, : l + 1])
        act = torch.cat([self.act(prev, prev_valid), self.act.none.expand(b, p - 1, -1)], dim=1)
        ago = torch.arange(l + p, device=dev) - l
        z = self.inp(obs) + act + sinusoidal_embedding(ago, self.config.d_model)[None]
        if self.goal_token is not None:
            z = torch.cat([self.goal_token(self.normalize_goal(goal))[:, None], z], dim=1)
            valid = torch.cat([torch.ones(b, 1, dtype=torch.bool, device=dev), valid], dim=1)
        y = self.encoder(z, mask=attention_block_mask(valid, True, self.config.num_heads))
        return self.out(y[:, -p:])

    def loss_terms(self, batch: TorchBatch, generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        """Teacher-forced next-observation MSE (deterministic: `generator` is accepted for a common signature)."""
        plan = self.normalize(batch.plan_obs)
        goal = batch.goal if self.goal_token is not None else None
        pred = self._next_obs(self.normalize(batch.context_obs), batch.context_actions, batch.mask, plan[:, :-1], goal)
        terms = {"next_obs": F.mse_loss(pred, plan[:, 1:])}  # teacher forcing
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
        **unused: Any,
    ) -> SampledPlan:
        """Roll out H - 1 predicted observations after the current one (deterministic; sampling options ignored)."""
        ctx = self.normalize(context_obs)
        goal = goal if self.goal_token is not None else None
        plan = self.normalize(current_obs)[:, None]
        for _ in range(self.config.horizon - 1):  # no KV cache: each step re-reads the whole window
            nxt = self._next_obs(ctx, context_actions, mask, plan, goal)[:, -1:]
            plan = torch.cat([plan, nxt], dim=1)
        obs = self.unnormalize(plan)
        return SampledPlan(obs=obs, actions=self.actions_for(obs))
