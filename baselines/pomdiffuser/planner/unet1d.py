"""A Janner-style temporal UNet denoiser (Diffuser, 2022) conditioned on memory by FiLM (used for SMNIST)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from pomdiffuser.layers import StepEmbedding, masked_mean


@dataclass(frozen=True)
class UNet1DConfig:
    dim: int = 32  # channels of the first level
    dim_mults: tuple[int, ...] = (1, 2, 4)
    kernel_size: int = 5


def _groups(channels: int) -> int:
    return math.gcd(8, channels)


class ConvBlock(nn.Sequential):
    def __init__(self, cin: int, cout: int, kernel_size: int) -> None:
        super().__init__(
            nn.Conv1d(cin, cout, kernel_size, padding=kernel_size // 2), nn.GroupNorm(_groups(cout), cout), nn.Mish()
        )


class ResidualTemporalBlock(nn.Module):
    """Two conv blocks; the condition c (B, C) sets a per-channel scale and shift between them (FiLM)."""

    def __init__(self, cin: int, cout: int, cond_dim: int, kernel_size: int) -> None:
        super().__init__()
        self.block1 = ConvBlock(cin, cout, kernel_size)
        self.block2 = ConvBlock(cout, cout, kernel_size)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * cout))
        self.skip = nn.Conv1d(cin, cout, 1) if cin != cout else nn.Identity()

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        scale, shift = self.film(c)[..., None].chunk(2, dim=1)
        h = self.block1(x) * (1 + scale) + shift
        return self.block2(h) + self.skip(x)


class UNet1D(nn.Module):
    """ε̂(τ^k, k, h): a 1D UNet over the plan's time axis; h is pooled over its valid tokens.

    Any horizon works: the time axis is right-padded to a multiple of 2^(levels-1) and cropped back.
    """

    def __init__(self, plan_dim: int, memory_dim: int, config: UNet1DConfig = UNet1DConfig()) -> None:
        super().__init__()
        self.config = config
        dims = [plan_dim] + [config.dim * m for m in config.dim_mults]
        cond = config.dim * 4
        ks = config.kernel_size
        self.step_emb = StepEmbedding(cond)
        self.mem_mlp = nn.Sequential(nn.Linear(memory_dim, cond), nn.Mish(), nn.Linear(cond, cond))
        self.downs = nn.ModuleList()
        self.ups = nn.ModuleList()
        n = len(dims) - 1
        for i, (cin, cout) in enumerate(zip(dims[:-1], dims[1:])):
            last = i == n - 1
            self.downs.append(
                nn.ModuleList(
                    [
                        ResidualTemporalBlock(cin, cout, cond, ks),
                        ResidualTemporalBlock(cout, cout, cond, ks),
                        nn.Conv1d(cout, cout, 3, stride=2, padding=1) if not last else nn.Identity(),
                    ]
                )
            )
        mid = dims[-1]
        self.mid1 = ResidualTemporalBlock(mid, mid, cond, ks)
        self.mid2 = ResidualTemporalBlock(mid, mid, cond, ks)
        for cin, cout in reversed(list(zip(dims[1:-1], dims[2:]))):
            self.ups.append(
                nn.ModuleList(
                    [
                        ResidualTemporalBlock(cout * 2, cin, cond, ks),
                        ResidualTemporalBlock(cin, cin, cond, ks),
                        nn.ConvTranspose1d(cin, cin, 4, stride=2, padding=1),
                    ]
                )
            )
        self.final = nn.Sequential(ConvBlock(dims[1], dims[1], ks), nn.Conv1d(dims[1], plan_dim, 1))
        self.factor = 2 ** (n - 1)

    def forward(
        self, x: torch.Tensor, k: torch.Tensor, memory: torch.Tensor, memory_mask: torch.Tensor
    ) -> torch.Tensor:
        """x (B, H, D), k (B,), memory (B, M, E), memory_mask (B, M) -> ε̂ (B, H, D)."""
        h = x.shape[1]
        pad = (-h) % self.factor
        y = F.pad(x.transpose(1, 2), (0, pad))  # (B, D, H')
        c = self.step_emb(k) + self.mem_mlp(masked_mean(memory, memory_mask))
        skips = []
        for b1, b2, down in self.downs:
            y = b2(b1(y, c), c)
            skips.append(y)
            y = down(y)
        y = self.mid2(self.mid1(y, c), c)
        for b1, b2, up in self.ups:  # as in Janner et al., the first level's skip is not used
            y = b2(b1(torch.cat([y, skips.pop()], dim=1), c), c)
            y = up(y)
        return self.final(y)[:, :, :h].transpose(1, 2)
