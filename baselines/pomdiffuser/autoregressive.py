"""The autoregressive Transformer baseline: next-observation prediction, teacher-forced in training,
rolled out one step at a time at inference (where its errors compound, section 5.2).

With `plan_actions` it also predicts each plan step's (Box) action from the steps before it, the
previous plan actions among them (the true ones in training, its own at inference), and plays
them: on SMNIST the next emitted pixel, as the paper's autoregressive baseline predicts it. The
rollout decodes over cached keys and values (`kv_cache.py`), one attention row per step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from pomdiffuser.batch import TorchBatch, prev_action_valid
from pomdiffuser.inverse_dynamics import InverseDynamicsConfig
from pomdiffuser.kv_cache import CachedEncoder
from pomdiffuser.layers import (
    ActionEmbedding,
    ActionSpec,
    attention_block_mask,
    sinusoidal_embedding,
)
from pomdiffuser.model_base import PlanningModel, SampledPlan
from pomdp_plan_bench.errors import InvalidModelConfig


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
    # predict and play each plan step's Box action (needs inverse_dynamics None: nothing to infer)
    plan_actions: bool = False


class AutoregressiveTransformer(PlanningModel):
    """A causal (GPT-style) Transformer over [goal ; o_1..o_L ; o_t, ô_{t+1}, ...] predicting o_{i+1} at i.

    Context steps carry their previous action; plan steps do not (their actions are unknown while
    rolling out), in training as at inference, unless the model plans its actions (`plan_actions`):
    then plan step i carries a_{i-1} and also predicts a_i. The goal, if any, is the first token.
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
        self.action_out: nn.Module | None = None
        if config.plan_actions:
            if config.action.discrete or config.inverse_dynamics is not None:
                raise InvalidModelConfig(
                    "the autoregressive plan_actions needs Box actions and no inverse dynamics (its predicted "
                    f"actions are played); got {'discrete' if config.action.discrete else 'Box'} actions, inverse "
                    f"dynamics {'on' if config.inverse_dynamics is not None else 'off'} (remove [model.inverse_dynamics])."
                )
            self._init_planned_actions(config.action.n)
            self.action_out = nn.Sequential(nn.LayerNorm(e), nn.Linear(e, config.action.n))

    def _tokens(
        self,
        context_obs: torch.Tensor,
        context_actions: torch.Tensor,
        mask: torch.Tensor,
        plan_obs: torch.Tensor,
        plan_prev: torch.Tensor | None,
        goal: torch.Tensor | None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The input tokens (B, T, E) and their validity (B, T) of a window and its first P plan steps.

        Inputs are normalized; `plan_prev` (B, P - 1, A): the normalized actions of plan steps 0..P-2,
        carried by plan steps 1..P-1 (None: they carry "no action").
        """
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
        if plan_prev is None:
            plan_act = self.act.none.expand(b, p - 1, -1)
        else:
            plan_act = self.act.proj(plan_prev)
        act = torch.cat([self.act(prev, prev_valid), plan_act], dim=1)
        ago = torch.arange(l + p, device=dev) - l
        z = self.inp(obs) + act + sinusoidal_embedding(ago, self.config.d_model)[None]
        if self.goal_token is not None:
            z = torch.cat([self.goal_token(self.normalize_goal(goal))[:, None], z], dim=1)
            valid = torch.cat([torch.ones(b, 1, dtype=torch.bool, device=dev), valid], dim=1)
        return z, valid

    def _outputs(self, *window: Any) -> torch.Tensor:
        """The encoder's outputs (B, P, E) at the plan steps of `_tokens(*window)` (teacher forcing)."""
        z, valid = self._tokens(*window)
        p = window[3].shape[1]
        if bool(valid.all()):  # no padding: SDPA's fused causal kernel
            y = self.encoder(
                z, mask=nn.Transformer.generate_square_subsequent_mask(z.shape[1], device=z.device), is_causal=True
            )
        else:
            y = self.encoder(z, mask=attention_block_mask(valid, True, self.config.num_heads))
        return y[:, -p:]

    def normalize_actions(self, actions: torch.Tensor) -> torch.Tensor:
        a = actions.reshape(*actions.shape[:2], self.config.action.n).float()
        return (a - self.action_mean) / self.action_std

    def loss_terms(self, batch: TorchBatch, generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        """Teacher-forced next-observation MSE (deterministic: `generator` is accepted for a common signature)."""
        plan = self.normalize(batch.plan_obs)
        goal = batch.goal if self.goal_token is not None else None
        ctx = (self.normalize(batch.context_obs), batch.context_actions, batch.mask)
        if self.action_out is None:
            y = self._outputs(*ctx, plan[:, :-1], None, goal)
            terms = {"next_obs": F.mse_loss(self.out(y), plan[:, 1:])}  # teacher forcing
            terms.update(self.inverse_dynamics_terms(batch))
            return terms
        actions = self.normalize_actions(batch.plan_actions)
        y = self._outputs(*ctx, plan, actions[:, :-1], goal)  # teacher forcing: the true previous actions
        err = (self.action_out(y) - actions).pow(2).mean(-1)  # (B, H)
        weight = batch.plan_mask.float() if batch.plan_mask is not None else torch.ones_like(err)
        return {
            "next_obs": F.mse_loss(self.out(y[:, :-1]), plan[:, 1:]),
            "next_action": (err * weight).sum() / weight.sum().clamp_min(1.0),
        }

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
        """Roll out H - 1 predicted observations after the current one, and with `plan_actions` the H
        actions, each step fed the model's own previous predictions (deterministic; sampling options ignored)."""
        goal = goal if self.goal_token is not None else None
        current = self.normalize(current_obs)[:, None]
        cache = CachedEncoder(self.encoder)
        y = cache.prefill(*self._tokens(self.normalize(context_obs), context_actions, mask, current, None, goal))[:, -1]
        obs, actions = [current[:, 0]], []
        for i in range(self.config.horizon):
            if self.action_out is not None:
                actions.append(self.action_out(y))
            if i == self.config.horizon - 1:
                break
            obs.append(self.out(y))
            act = self.act.proj(actions[-1]) if actions else self.act.none.expand_as(y)
            ago = torch.full((1,), i + 1, device=y.device)
            y = cache.step(self.inp(obs[-1]) + act + sinusoidal_embedding(ago, self.config.d_model))
        plan_obs = self.unnormalize(torch.stack(obs, dim=1))
        if self.action_out is None:
            return SampledPlan(obs=plan_obs, actions=self.actions_for(plan_obs))
        planned = torch.stack(actions, dim=1) * self.action_std + self.action_mean
        return SampledPlan(
            obs=plan_obs, actions=torch.maximum(torch.minimum(planned, self.action_high), self.action_low)
        )
