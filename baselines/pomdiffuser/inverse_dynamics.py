"""Inverse dynamics (eq. 10): a Transformer encoder maps the whole planned trajectory to its actions."""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from pomdiffuser.layers import ActionSpec, sinusoidal_embedding


@dataclass(frozen=True)
class InverseDynamicsConfig:
    d_model: int = 64
    num_layers: int = 2
    num_heads: int = 4
    dropout: float = 0.0


class InverseDynamics(nn.Module):
    """a_{1:H} = f(o_t, ..., o_{t+H-1}): bidirectional attention over the plan, one action per step.

    In a POMDP the action between two frames can be ambiguous, so every action sees the whole plan
    (plan[:, 0] is the current observation). Discrete actions get logits (B, H, n) and a
    cross-entropy loss; Box actions get a regression (B, H, n) and an MSE loss.
    """

    def __init__(
        self, obs_dim: int, action: ActionSpec, config: InverseDynamicsConfig = InverseDynamicsConfig()
    ) -> None:
        super().__init__()
        self.config = config
        self.action = action
        e = config.d_model
        self.inp = nn.Sequential(nn.Linear(obs_dim, e), nn.GELU(), nn.Linear(e, e))
        layer = nn.TransformerEncoderLayer(
            e,
            config.num_heads,
            dim_feedforward=4 * e,
            dropout=config.dropout,
            activation="gelu",
            batch_first=True,
            norm_first=True,
        )
        self.encoder = nn.TransformerEncoder(layer, config.num_layers, enable_nested_tensor=False)
        self.head = nn.Sequential(nn.LayerNorm(e), nn.Linear(e, action.n))

    def forward(self, plan_obs: torch.Tensor) -> torch.Tensor:
        """plan_obs (B, H, D) -> logits or actions (B, H, n)."""
        h = plan_obs.shape[1]
        z = self.inp(plan_obs) + sinusoidal_embedding(torch.arange(h, device=plan_obs.device), self.config.d_model)
        return self.head(self.encoder(z))

    def loss(
        self, plan_obs: torch.Tensor, plan_actions: torch.Tensor, mask: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Mean loss over the plan steps, or over those where `mask` (B, H) is True."""
        out = self(plan_obs)
        if self.action.discrete:
            per_step = F.cross_entropy(out.transpose(1, 2), plan_actions.long(), reduction="none")  # (B, H)
        else:
            per_step = F.mse_loss(out, plan_actions.float(), reduction="none").mean(-1)
        if mask is None:
            return per_step.mean()
        m = mask.float()
        return (per_step * m).sum() / m.sum().clamp_min(1.0)

    @torch.no_grad()
    def predict(self, plan_obs: torch.Tensor) -> torch.Tensor:
        """(B, H, D) -> (B, H) int64 (argmax) or (B, H, n) float32."""
        out = self(plan_obs)
        return out.argmax(dim=-1) if self.action.discrete else out
