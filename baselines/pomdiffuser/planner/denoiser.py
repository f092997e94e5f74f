"""Transformer-decoder denoiser (eqs. 8-9): z^0 = MLP([τ^k, p, k]); z^{l+1} = Decoder^l(z^l, h); ε̂ = Linear(z^L)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from pomdiffuser.layers import StepEmbedding, sinusoidal_embedding
from pomdp_plan_bench.errors import InvalidModelConfig


@dataclass(frozen=True)
class TransformerDenoiserConfig:
    d_model: int = 64
    num_layers: int = 2
    num_heads: int = 4
    dropout: float = 0.0
    # P > 0: plan step k and a memory token of the step `ago` steps before the present get the same
    # learned code when their times agree modulo P ((k + ago) % P == 0), so a plan step can find
    # the context steps of its phase by matching codes (SMNIST: the pixel index, P = 784). Needs a
    # memory with one token per step (the Transformer memory, or the GRU or SSM with step_tokens).
    time_period: int = 0
    # With time_period: plan step k cross-attends only to the memory tokens of its phase (and to
    # tokens of no step, such as the goal), a hard mask instead of codes to be matched. A change of
    # the method, for measuring whether a planner fails to find the context it needs or to read it.
    time_mask: bool = False
    # With time_mask: plan step k sees only the token exactly one period before it (its phase's
    # latest context step) and tokens of no step. On SMNIST that is the second digit's pixel only,
    # so the first digit's pixel, 784 steps earlier, reaches the planner only if the memory carried it.
    time_mask_last: bool = False


class TransformerDenoiser(nn.Module):
    """Predicts the noise ε of a noisy plan τ^k (B, H, D) given memory tokens h (B, M, E).

    Self-attention over the H plan steps (bidirectional: the whole plan is denoised at once), then
    cross-attention to the memory tokens (padded ones masked out), then an MLP, per layer (pre-norm).
    """

    def __init__(
        self, plan_dim: int, memory_dim: int, config: TransformerDenoiserConfig = TransformerDenoiserConfig()
    ) -> None:
        super().__init__()
        # Every plan step passes through a d_model-wide stream, and ε̂ must give back all plan_dim
        # values of it: narrower than the plan step, the denoiser cannot represent the plan.
        if config.d_model < plan_dim:
            raise InvalidModelConfig(
                f"TransformerDenoiser d_model = {config.d_model} is narrower than the plan step ({plan_dim} values); "
                f"set planner d_model >= {plan_dim}."
            )
        if config.d_model % config.num_heads:
            raise InvalidModelConfig(
                f"TransformerDenoiser d_model = {config.d_model} is not divisible by num_heads = {config.num_heads}."
            )
        self.config = config
        e = config.d_model
        self.step_emb = StepEmbedding(e)
        self.inp = nn.Sequential(nn.Linear(plan_dim + 2 * e, 2 * e), nn.Mish(), nn.Linear(2 * e, e))
        self.mem_proj = nn.Linear(memory_dim, e) if memory_dim != e else nn.Identity()
        layer = nn.TransformerDecoderLayer(
            e,
            config.num_heads,
            dim_feedforward=4 * e,
            dropout=config.dropout,
            activation="gelu",
            batch_first=True,
            norm_first=True,
        )
        self.decoder = nn.TransformerDecoder(layer, config.num_layers)
        self.out = nn.Sequential(nn.LayerNorm(e), nn.Linear(e, plan_dim))
        if config.time_period < 0:
            raise InvalidModelConfig(f"TransformerDenoiser time_period = {config.time_period} must be >= 0 (0: off).")
        if config.time_mask and not config.time_period:
            raise InvalidModelConfig(
                "TransformerDenoiser time_mask = true needs time_period > 0 (the phase to mask by)."
            )
        if config.time_mask_last and not config.time_mask:
            raise InvalidModelConfig(
                "TransformerDenoiser time_mask_last = true needs time_mask = true (it narrows that mask)."
            )
        self.time_code = nn.Embedding(config.time_period, e) if config.time_period else None

    @property
    def reads_token_steps(self) -> bool:
        """Whether it reads each memory token's step (`memory_ago`): with time codes (`time_period`).
        A model hands it `memory_ago` then, and needs a memory whose `tokens_per_step` holds."""
        return self.time_code is not None

    def forward(
        self,
        x: torch.Tensor,
        k: torch.Tensor,
        memory: torch.Tensor,
        memory_mask: torch.Tensor,
        memory_ago: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """x (B, H, D) noisy plan, k (B,) int64 step, memory (B, M, E), memory_mask (B, M) bool -> ε̂ (B, H, D).

        `memory_ago` (M,): each memory token's steps before the present (-1: none), for `time_period`.
        """
        b, h, _ = x.shape
        pos = sinusoidal_embedding(torch.arange(h, device=x.device), self.config.d_model)[None].expand(b, h, -1)
        kk = self.step_emb(k)[:, None].expand(b, h, -1)
        z = self.inp(torch.cat([x, pos, kk], dim=-1))
        mem = self.mem_proj(memory)
        if self.time_code is not None:
            plan_code, memory_code = self.time_codes(h, memory_ago)
            z, mem = z + plan_code[None], mem + memory_code[None]
        if self.config.time_mask:
            # one (H, M) mask for the whole batch when it has no padding, built from one row only
            if bool(memory_mask.all()):
                blocked = self.phase_mask(h, memory_ago, memory_mask[:1])[0]
            else:
                blocked = self.phase_mask(h, memory_ago, memory_mask).repeat_interleave(self.config.num_heads, dim=0)
            z = self.decoder(z, mem, memory_mask=blocked)
        else:
            z = self.decoder(z, mem, memory_key_padding_mask=~memory_mask)
        return self.out(z)

    def phase_mask(self, horizon: int, memory_ago: torch.Tensor | None, memory_mask: torch.Tensor) -> torch.Tensor:
        """(B, H, M) bool, True = blocked: plan step k sees the valid tokens of its phase and of no step.

        With `time_mask_last`, of its phase only the token one period before it. A plan step with no
        such token (a short context) sees every valid token rather than none.
        """
        assert memory_ago is not None  # time_codes has checked it
        k = torch.arange(horizon, device=memory_ago.device)
        behind = k[:, None] + memory_ago[None, :]  # (H, M) steps from each token to each plan step
        if self.config.time_mask_last:
            same_phase = behind == self.config.time_period
        else:
            same_phase = behind.remainder(self.config.time_period) == 0
        allowed = (same_phase & (memory_ago >= 0)[None]) | (memory_ago < 0)[None]  # (H, M)
        allowed = allowed[None] & memory_mask[:, None]  # (B, H, M)
        none = ~allowed.any(-1, keepdim=True)
        allowed = torch.where(none, memory_mask[:, None].expand_as(allowed), allowed)
        return ~allowed

    def time_codes(self, horizon: int, memory_ago: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        """(H, E) the plan steps' time codes and (M, E) the memory tokens' (zero for a token of no step)."""
        if self.time_code is None or memory_ago is None:
            raise InvalidModelConfig(
                "TransformerDenoiser time_period needs a memory with one token per step (the Transformer memory, "
                "or the GRU or SSM memory with step_tokens = true)."
            )
        period = self.config.time_period
        plan = self.time_code(torch.arange(horizon, device=memory_ago.device) % period)
        memory = self.time_code((-memory_ago).remainder(period)) * (memory_ago >= 0)[:, None].to(plan.dtype)
        return plan, memory
