"""An auxiliary belief loss: read the observation seen at a queried offset out of the memory tokens.

The belief probe (`pomdp-bench probe`) found the trained SSM's belief holding less of the maze than
an untrained one: the planning loss alone lets the memory forget the map. This readout gives the
memory a reason to keep it. For K context steps drawn per window, a query made of the step's
dead-reckoned offset from the present (odometry) cross-attends to the memory tokens, and a small
head predicts the (normalized) observation seen there; its MSE is added to the loss with
`belief_loss_weight`. At a given offset the view is the same whichever visit is drawn, so the target
is a function of the map and the path, which is what a belief should hold.

With `belief_token_radius` R > 0 the readout also serves the planner: its features at every offset
within R of the agent become (2R + 1)^P extra planner tokens, so the planner reads "what is one
step left of here" from one token whatever the memory's own token layout (the SSM's is 17 state
tokens), as it does from the Transformer memory's odometry tokens.
"""

from __future__ import annotations

import torch
from torch import nn

from pomdiffuser.batch import MemoryInputs, prev_action_valid
from pomdiffuser.memory.base import MemoryTokens
from pomdiffuser.memory.odometry import dead_reckoning, position_embedding


class BeliefReadout(nn.Module):
    """Offset queries (B, K, P) x memory tokens -> predicted observations (B, K, out_dim)."""

    def __init__(self, d_model: int, out_dim: int, num_heads: int = 4) -> None:
        super().__init__()
        self.d_model = d_model
        self.query = nn.Sequential(nn.Linear(d_model, d_model), nn.GELU(), nn.Linear(d_model, d_model))
        self.attn = nn.MultiheadAttention(d_model, num_heads, batch_first=True)
        self.head = nn.Sequential(
            nn.LayerNorm(d_model), nn.Linear(d_model, 2 * d_model), nn.GELU(), nn.Linear(2 * d_model, out_dim)
        )

    def features(self, tokens: MemoryTokens, offsets: torch.Tensor) -> torch.Tensor:
        """(B, K, d_model): what the memory holds about each offset, before the observation head."""
        q = self.query(position_embedding(offsets, self.d_model))
        out, _ = self.attn(q, tokens.tokens, tokens.tokens, key_padding_mask=~tokens.mask, need_weights=False)
        return out + q

    def forward(self, tokens: MemoryTokens, offsets: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(tokens, offsets))


def offset_grid(radius: int, axes: int) -> torch.Tensor:
    """((2 radius + 1)^axes, axes) every offset with each coordinate in [-radius, radius]."""
    side = torch.arange(-radius, radius + 1, dtype=torch.float32)
    return torch.cartesian_prod(*[side] * axes).reshape(-1, axes)


def belief_loss(
    readout: BeliefReadout,
    tokens: MemoryTokens,
    inputs: MemoryInputs,
    normalized_obs: torch.Tensor,
    displacement: torch.Tensor,
    queries: int,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """MSE of the observations read at `queries` random real steps of each window (normalized, the given columns).

    inputs: the memory sequence (context plus the current step); normalized_obs (B, L+1, C) its
    observations in the columns to predict. Offsets are relative to the present, as the planner sees.
    """
    valid = inputs.mask
    offsets_all = dead_reckoning(inputs.prev_actions, prev_action_valid(valid) & valid, displacement)  # (B, L+1, P)
    weights = valid.float() + 1e-6  # padded steps are (almost) never drawn; their targets are masked anyway
    idx = torch.multinomial(weights, queries, replacement=True, generator=generator)  # (B, K)
    offsets = torch.gather(offsets_all, 1, idx[..., None].expand(-1, -1, offsets_all.shape[-1]))
    target = torch.gather(normalized_obs, 1, idx[..., None].expand(-1, -1, normalized_obs.shape[-1]))
    real = torch.gather(valid, 1, idx).float()[..., None]
    err = (readout(tokens, offsets) - target).pow(2) * real
    return err.sum() / (real.sum() * target.shape[-1]).clamp_min(1.0)
