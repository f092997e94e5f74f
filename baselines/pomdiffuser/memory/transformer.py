"""Transformer memory (Transformer-POMDiffuser): the last N context steps kept as tokens (eq. 6)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from pomdiffuser.batch import prev_action_valid
from pomdiffuser.layers import (
    ActionSpec,
    ObsActionEmbedding,
    attention_block_mask,
    sinusoidal_embedding,
)
from pomdiffuser.memory.base import Memory, MemoryTokens, step_tokens
from pomdiffuser.memory.odometry import check_odometry, dead_reckoning, odometry_rows, position_embedding

__all__ = ["TransformerMemory", "TransformerMemoryConfig", "dead_reckoning"]

# Windows at least this long encode each left-padded row's valid suffix on its own (on CPU): the
# per-row calls beat one materialized block mask from about L = 256 (1.5x at L = 301, 2.5x at 2,600)
# and lose below it (0.8x at L = 101; benchmarks/transformer_memory_padding.py). On an accelerator
# the one masked call of the whole batch is kept: a row per launch would serialize it.
SUFFIX_MIN_LENGTH = 256


@dataclass(frozen=True)
class TransformerMemoryConfig:
    d_model: int = 64
    num_layers: int = 2
    num_heads: int = 4
    max_len: int = 512  # N: only the last N steps of the context are kept
    causal: bool = True
    dropout: float = 0.0
    # Odometry: the displacement each discrete action causes (the maze's [[-1, 0], [1, 0], [0, -1],
    # [0, 1]]: up, down, left, right in (row, col)). Set, every token also carries the position of
    # its step relative to the present, dead-reckoned from the actions after it, as sinusoids per
    # axis: the planner can then look up what was seen at a given offset instead of learning to
    # integrate the action sequence. () = positions in time only.
    odometry: tuple[tuple[float, ...], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "odometry", odometry_rows(self.odometry))


def valid_suffix_starts(mask: torch.Tensor) -> list[int] | None:
    """Where each row's valid steps begin, if every row of (B, L) `mask` is padding then valid steps
    (left padding, as the window sampler pads); None for any other pattern."""
    counts = mask.sum(dim=1)
    starts = mask.shape[1] - counts
    suffix = torch.arange(mask.shape[1], device=mask.device)[None] >= starts[:, None]
    return starts.tolist() if bool(torch.equal(suffix, mask)) else None


class TransformerMemory(Memory):
    """A pre-norm Transformer encoder over the last N (o_t, a_{t-1}) steps; all N outputs are tokens (M = N).

    Positions count back from the present (the current step is 0, the one before 1, ...), so left
    padding and truncation do not move them; they enter as sinusoids, so N is not a learned size.
    `causal=True` (the default) lets step t attend to steps <= t only: the tokens of a prefix do not
    change when the context grows, as for the recurrent memories. With `causal=False` every token
    sees the whole window (more mixing, same cost). Padded steps are never attended to; a padded
    step attends to itself only, so no row of the attention is empty (which would give NaN).
    """

    @property
    def tokens_per_step(self) -> bool:
        return True  # every kept step's output is a token

    def __init__(
        self, obs_dim: int, action: ActionSpec, config: TransformerMemoryConfig = TransformerMemoryConfig()
    ) -> None:
        super().__init__()
        self.config = config
        self.d_model = config.d_model
        self.embed = ObsActionEmbedding(obs_dim, action, config.d_model)
        layer = nn.TransformerEncoderLayer(
            config.d_model,
            config.num_heads,
            dim_feedforward=4 * config.d_model,
            dropout=config.dropout,
            activation="gelu",
            batch_first=True,
            norm_first=True,
        )
        self.encoder = nn.TransformerEncoder(layer, config.num_layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(config.d_model)
        if config.odometry:
            self.register_buffer("displacement", check_odometry(config.odometry, action), persistent=False)

    def position_embedding(self, prev_actions: torch.Tensor, valid_prev: torch.Tensor) -> torch.Tensor:
        """(B, L, d_model) sinusoids of each step's dead-reckoned position, d_model / P features per axis."""
        return position_embedding(dead_reckoning(prev_actions, valid_prev, self.displacement), self.d_model)

    def sequence(self, obs: torch.Tensor, prev_actions: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, None]:
        n = self.config.max_len
        valid_prev = prev_action_valid(mask)
        obs, prev_actions, mask, valid_prev = obs[:, -n:], prev_actions[:, -n:], mask[:, -n:], valid_prev[:, -n:]
        l = mask.shape[1]
        x = self.embed(obs, prev_actions, valid_prev)
        ago = torch.arange(l - 1, -1, -1, device=x.device)
        x = x + sinusoidal_embedding(ago, self.d_model)[None]
        if self.config.odometry:
            x = x + self.position_embedding(prev_actions, valid_prev & mask)
        if bool(mask.all()):  # no padding: a shared (L, L) mask lets SDPA use its fused causal kernel
            causal = self.config.causal
            attn_mask = nn.Transformer.generate_square_subsequent_mask(l, device=x.device) if causal else None
            out = self.encoder(x, mask=attn_mask, is_causal=causal)
        elif x.device.type == "cpu" and l >= SUFFIX_MIN_LENGTH and (starts := valid_suffix_starts(mask)) is not None:
            out = self._encode_suffixes(x, starts)
        else:
            attn_mask = attention_block_mask(mask, self.config.causal, self.config.num_heads)  # (B*heads, L, L)
            out = self.encoder(x, mask=attn_mask)
        out = self.norm(out)
        return out, None

    def _encode_suffixes(self, x: torch.Tensor, starts: list[int]) -> torch.Tensor:
        """The encoder over each row's valid suffix x[b, starts[b]:], padded back with zeros.

        Equal, at every valid position, to the block-masked encoder over the whole window (a valid
        step attends only to valid steps, all of them after the padding), but each row runs the fused
        kernel of an unmasked sequence (faster on CPU for long windows: SUFFIX_MIN_LENGTH)."""
        causal = self.config.causal
        rows = []
        for row, start in zip(x, starts, strict=True):
            valid = row[start:][None]
            if valid.shape[1] == 0:
                rows.append(torch.zeros_like(row))
                continue
            attn_mask = (
                nn.Transformer.generate_square_subsequent_mask(valid.shape[1], device=x.device) if causal else None
            )
            encoded = self.encoder(valid, mask=attn_mask, is_causal=causal)[0]
            rows.append(torch.cat([row.new_zeros(start, row.shape[-1]), encoded]) if start else encoded)
        return torch.stack(rows)

    def forward(self, obs: torch.Tensor, prev_actions: torch.Tensor, mask: torch.Tensor) -> MemoryTokens:
        out, _ = self.sequence(obs, prev_actions, mask)
        return step_tokens(out, mask[:, -self.config.max_len :])
