"""Plan autoencoder for latent-level planning (section 3.4, appendix E).

A deterministic residual 1D-conv autoencoder with a bottleneck: the plan (B, H, D) is downsampled
in time by 2^num_down to latents (B, H / 2^num_down, latent_dim), then decoded back. Train it first
(`loss`), freeze it, then diffuse in its latent space (POMDiffuser with `autoencoder=` set).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from pomdp_plan_bench.errors import InvalidModelConfig


@dataclass(frozen=True)
class AutoencoderConfig:
    hidden: int = 64
    latent_dim: int = 8
    num_down: int = 2  # temporal downsampling factor 2^num_down
    blocks_per_level: int = 1


class ResBlock1d(nn.Module):
    def __init__(self, ch: int) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.GroupNorm(1, ch),
            nn.Mish(),
            nn.Conv1d(ch, ch, 3, padding=1),
            nn.GroupNorm(1, ch),
            nn.Mish(),
            nn.Conv1d(ch, ch, 3, padding=1),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.net(x)


class PlanAutoencoder(nn.Module):
    """encode (B, H, D) -> (B, H / f, latent_dim); decode back. H must be a multiple of f = 2^num_down."""

    def __init__(self, obs_dim: int, config: AutoencoderConfig = AutoencoderConfig()) -> None:
        super().__init__()
        self.config = config
        self.factor = 2**config.num_down
        c = config.hidden
        enc: list[nn.Module] = [nn.Conv1d(obs_dim, c, 3, padding=1)]
        dec: list[nn.Module] = [nn.Conv1d(config.latent_dim, c, 3, padding=1)]
        for _ in range(config.num_down):
            enc += [ResBlock1d(c) for _ in range(config.blocks_per_level)] + [nn.Conv1d(c, c, 4, stride=2, padding=1)]
            dec += [ResBlock1d(c) for _ in range(config.blocks_per_level)] + [
                nn.ConvTranspose1d(c, c, 4, stride=2, padding=1)
            ]
        enc += [ResBlock1d(c), nn.GroupNorm(1, c), nn.Mish(), nn.Conv1d(c, config.latent_dim, 1)]
        dec += [ResBlock1d(c), nn.GroupNorm(1, c), nn.Mish(), nn.Conv1d(c, obs_dim, 1)]
        self.encoder = nn.Sequential(*enc)
        self.decoder = nn.Sequential(*dec)

    def latent_length(self, horizon: int) -> int:
        if horizon % self.factor:
            raise InvalidModelConfig(
                f"horizon {horizon} is not a multiple of the autoencoder's downsampling factor {self.factor}; "
                f"pick a horizon divisible by {self.factor} or lower num_down."
            )
        return horizon // self.factor

    def encode(self, plan_obs: torch.Tensor) -> torch.Tensor:
        self.latent_length(plan_obs.shape[1])
        return self.encoder(plan_obs.transpose(1, 2)).transpose(1, 2)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        return self.decoder(z.transpose(1, 2)).transpose(1, 2)

    def loss(self, plan_obs: torch.Tensor) -> torch.Tensor:
        """Reconstruction MSE of (B, H, D) plans (already normalized by the caller)."""
        return F.mse_loss(self.decode(self.encode(plan_obs)), plan_obs)
