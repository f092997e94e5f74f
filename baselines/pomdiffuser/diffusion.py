"""Gaussian diffusion over plans: the cosine schedule, the ε, x0 and v objectives, DDPM and DDIM sampling.

The network's output means what `DiffusionConfig.objective` says: ε (the paper's eqs. 3/7), the
clean plan x_0 (Janner et al.'s Diffuser on maze2d, `predict_epsilon=False`) or the velocity
v = sqrt(ᾱ) ε - sqrt(1 - ᾱ) x_0 (Salimans & Ho, 2022). Every sampler first turns the output into
the pair (x̂_0, ε̂) by :meth:`GaussianDiffusion.split_output`, so DDPM and DDIM are one formula per
objective. Why the objective matters: the ε loss weights the x_0 error by the SNR ᾱ/(1 - ᾱ),
which under the cosine schedule with K = 50 is 571 at k = 0 and 1e-6 at k = 49, so the noise
levels where a plan's shape is decided get almost no gradient; the x0 loss weights them equally.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import nn

from pomdp_plan_bench.errors import InvalidModelConfig

# (x_k (B, H, D), k (B,)) -> the network's output (B, H, D): ε̂, x̂_0 or v̂ by the objective
DenoiserFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
OBJECTIVES: tuple[str, ...] = ("eps", "x0", "v")


@dataclass(frozen=True)
class DiffusionConfig:
    num_steps: int = 100  # K
    schedule: str = "cosine"  # "cosine" (Nichol & Dhariwal, 2021) or "linear" (Ho et al., 2020)
    # Clamp x̂_0 to [-c, c] (normalized units) while sampling, None: no clamp. With few steps the
    # cosine schedule ends at ᾱ_K ~ 1e-5, so ε errors at the first steps are amplified ~1/sqrt(ᾱ_K)
    # (measured: plans off by 100x unclamped); Diffuser clamps to its [-1, 1] data range for this reason.
    clip_sample: float | None = 5.0
    objective: str = "eps"  # what the network predicts: "eps" (the paper), "x0" or "v"

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise InvalidModelConfig(f"objective {self.objective!r} is unknown; expected one of {OBJECTIVES}.")


def cosine_alphas_cumprod(num_steps: int, s: float = 0.008) -> torch.Tensor:
    """ᾱ_t = f(t)/f(0), f(t) = cos²((t/T + s)/(1 + s) · π/2), for t = 1..T, with β_t clipped at 0.999."""
    t = torch.arange(num_steps + 1, dtype=torch.float64) / num_steps
    f = torch.cos((t + s) / (1 + s) * math.pi / 2) ** 2
    betas = (1 - f[1:] / f[:-1]).clamp(max=0.999)
    return torch.cumprod(1 - betas, dim=0)


def linear_alphas_cumprod(num_steps: int, beta_start: float = 1e-4, beta_end: float = 2e-2) -> torch.Tensor:
    scale = 1000 / num_steps
    betas = torch.linspace(scale * beta_start, scale * beta_end, num_steps, dtype=torch.float64)
    return torch.cumprod(1 - betas, dim=0)


class GaussianDiffusion(nn.Module):
    """The schedule as buffers (index k = 0..K-1 is noise level t = k+1) and the samplers.

    Conditioning by inpainting: `sample(..., known=(mask, values))` overwrites the entries where
    mask (B, H) (whole steps) or (B, H, D) (single entries) is True with the clean values after
    every step and before the first one, as Diffuser does for the current state; the training loss
    can skip them through its `weight`, of either shape too.
    """

    def __init__(self, config: DiffusionConfig = DiffusionConfig()) -> None:
        super().__init__()
        if config.num_steps < 1:
            raise InvalidModelConfig(f"num_steps must be >= 1, got {config.num_steps}.")
        if config.schedule == "cosine":
            ac = cosine_alphas_cumprod(config.num_steps)
        elif config.schedule == "linear":
            ac = linear_alphas_cumprod(config.num_steps)
        else:
            raise InvalidModelConfig(f"schedule {config.schedule!r} is unknown; expected 'cosine' or 'linear'.")
        self.config = config
        self.num_steps = config.num_steps
        ac_prev = torch.cat([torch.ones(1, dtype=ac.dtype), ac[:-1]])
        betas = 1 - ac / ac_prev
        # float64 while deriving, float32 buffers (they follow .to(device))
        self.register_buffer("alphas_cumprod", ac.float())
        self.register_buffer("alphas_cumprod_prev", ac_prev.float())
        self.register_buffer("betas", betas.float())
        self.register_buffer("posterior_variance", (betas * (1 - ac_prev) / (1 - ac)).float())
        self.register_buffer("posterior_mean_coef1", (betas * ac_prev.sqrt() / (1 - ac)).float())
        self.register_buffer("posterior_mean_coef2", ((1 - ac_prev) * (1 - betas).sqrt() / (1 - ac)).float())

    @staticmethod
    def _at(buf: torch.Tensor, k: torch.Tensor, ndim: int) -> torch.Tensor:
        return buf[k].reshape(-1, *([1] * (ndim - 1)))

    def q_sample(self, x0: torch.Tensor, k: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """x_k = sqrt(ᾱ_k) x_0 + sqrt(1 - ᾱ_k) ε."""
        ac = self._at(self.alphas_cumprod, k, x0.ndim)
        return ac.sqrt() * x0 + (1 - ac).sqrt() * noise

    def split_output(self, out: torch.Tensor, x: torch.Tensor, k: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The network output at x_k -> (x̂_0, ε̂), unclamped, by the objective."""
        ac = self._at(self.alphas_cumprod, k, x.ndim)
        a, s = ac.sqrt(), (1 - ac).sqrt()
        objective = self.config.objective
        if objective == "eps":
            return (x - s * out) / a, out
        if objective == "x0":
            return out, (x - a * out) / s
        return a * x - s * out, s * x + a * out  # v = a ε - s x_0

    def target(self, x0: torch.Tensor, k: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """What the network is trained to output at x_k = q_sample(x0, k, noise)."""
        objective = self.config.objective
        if objective == "eps":
            return noise
        if objective == "x0":
            return x0
        ac = self._at(self.alphas_cumprod, k, x0.ndim)
        return ac.sqrt() * noise - (1 - ac).sqrt() * x0

    def predict_x0(
        self,
        x: torch.Tensor,
        k: torch.Tensor,
        out: torch.Tensor,
        x0_range: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """x̂_0 from the network output, clamped to ±clip_sample and, if given, to the per-dimension `x0_range` (low, high) (D,)."""
        x0 = self.split_output(out, x, k)[0]
        c = self.config.clip_sample
        x0 = x0.clamp(-c, c) if c is not None else x0
        return torch.maximum(torch.minimum(x0, x0_range[1]), x0_range[0]) if x0_range is not None else x0

    def posterior(self, x0: torch.Tensor, x: torch.Tensor, k: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and variance of q(x_{k-1} | x_k, x_0) (Ho et al., eqs. 6-7)."""
        mean = self._at(self.posterior_mean_coef1, k, x.ndim) * x0 + self._at(self.posterior_mean_coef2, k, x.ndim) * x
        return mean, self._at(self.posterior_variance, k, x.ndim)

    def training_loss(
        self,
        denoiser: DenoiserFn,
        x0: torch.Tensor,
        weight: torch.Tensor | None = None,
        known: tuple[torch.Tensor, torch.Tensor] | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """E_k,ε ||target - output(x_k, k)||² (target ε, x_0 or v by the objective), averaged over the
        entries where `weight` (B, H) or (B, H, D) is nonzero."""
        b = x0.shape[0]
        k = torch.randint(0, self.num_steps, (b,), device=x0.device, generator=generator)
        noise = torch.randn(x0.shape, device=x0.device, generator=generator, dtype=x0.dtype)
        xk = self.q_sample(x0, k, noise)
        if known is not None:
            xk = torch.where(_per_entry(known[0], xk), known[1], xk)
        err = (denoiser(xk, k) - self.target(x0, k, noise)).pow(2)  # (B, H, D)
        if weight is None:
            return err.mean()
        w = _per_entry(weight, err).to(err.dtype).expand_as(err)
        return (err * w).sum() / w.sum().clamp_min(1e-8)

    def timesteps(self, steps: int) -> list[int]:
        """`steps` noise levels from K-1 down to 0, evenly spaced (DDIM's sub-sequence)."""
        if not 1 <= steps <= self.num_steps:
            raise InvalidModelConfig(f"sampling steps must be in [1, {self.num_steps}], got {steps}.")
        ks = torch.linspace(self.num_steps - 1, 0, steps).round().long().tolist()
        return sorted(set(ks), reverse=True)

    def ddpm_step(
        self,
        out: torch.Tensor,
        x: torch.Tensor,
        k: int,
        noise: torch.Tensor,
        temperature: float = 1.0,
        x0_range: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """Ancestral step x_k -> x_{k-1} ~ N(posterior mean, temperature² · β̃_k)."""
        kk = torch.full((x.shape[0],), k, device=x.device, dtype=torch.long)
        mean, var = self.posterior(self.predict_x0(x, kk, out, x0_range), x, kk)
        return mean + (temperature * var.sqrt() * noise if k > 0 else 0.0)

    def ddim_step(
        self,
        out: torch.Tensor,
        x: torch.Tensor,
        k: int,
        k_prev: int,
        noise: torch.Tensor,
        eta: float = 0.0,
        temperature: float = 1.0,
        x0_range: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """DDIM step x_k -> x_{k_prev} (Song et al., 2021, eq. 12); k_prev = -1 means x_0."""
        kk = torch.full((x.shape[0],), k, device=x.device, dtype=torch.long)
        x0 = self.predict_x0(x, kk, out, x0_range)
        ac = self.alphas_cumprod[k]
        # ε̂ consistent with the clamped x̂_0 (for the ε objective without clamping it is the output itself)
        eps = (x - ac.sqrt() * x0) / (1 - ac).sqrt()
        ac_prev = self.alphas_cumprod[k_prev] if k_prev >= 0 else torch.ones_like(ac)
        sigma = eta * ((1 - ac_prev) / (1 - ac) * (1 - ac / ac_prev)).sqrt()
        direction = (1 - ac_prev - sigma**2).clamp_min(0).sqrt() * eps
        return ac_prev.sqrt() * x0 + direction + temperature * sigma * noise

    @torch.no_grad()
    def sample(
        self,
        denoiser: DenoiserFn,
        shape: tuple[int, ...],
        *,
        device: torch.device | str,
        method: str = "ddim",
        steps: int | None = None,
        eta: float = 0.0,
        temperature: float = 1.0,
        known: tuple[torch.Tensor, torch.Tensor] | None = None,
        generator: torch.Generator | None = None,
        x0_range: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """Draw x_0 (shape) from x_K ~ N(0, I).

        x0_range: per-dimension (low, high) bounds of the data (D,) that every x̂_0 is clamped to, as
        Diffuser clamps to its [-1, 1] data range. At the first step ᾱ_K ~ 1e-6 amplifies ε̂ errors
        ~1000x in x̂_0; clamped only to ±clip_sample that is a ±5σ junk plan, which DDIM (η = 0)
        then carries to the end (measured: DDIM plans of an overfit model off by 0.45 vs 0.06).

        method="ddpm": ancestral sampling with the posterior variance; with `steps` < K it runs on
        a sub-sequence as DDIM with η = 1 (the respaced DDPM). method="ddim": DDIM with `eta`
        (0 = deterministic given x_K). `temperature` scales the noise added at each step (not x_K).
        """
        if method not in ("ddpm", "ddim"):
            raise InvalidModelConfig(f"sampling method {method!r} is unknown; expected 'ddpm' or 'ddim'.")
        steps = steps if steps is not None else self.num_steps
        x = torch.randn(shape, device=device, generator=generator)

        def inpaint(x: torch.Tensor) -> torch.Tensor:
            return torch.where(_per_entry(known[0], x), known[1], x) if known is not None else x

        x = inpaint(x)
        ks = self.timesteps(steps)
        for i, k in enumerate(ks):
            k_prev = ks[i + 1] if i + 1 < len(ks) else -1
            out = denoiser(x, torch.full((shape[0],), k, device=device, dtype=torch.long))
            noise = torch.randn(shape, device=device, generator=generator)
            if method == "ddpm" and k_prev == k - 1:
                x = self.ddpm_step(out, x, k, noise, temperature, x0_range=x0_range)
            else:
                x = self.ddim_step(
                    out,
                    x,
                    k,
                    k_prev,
                    noise,
                    eta=1.0 if method == "ddpm" else eta,
                    temperature=temperature,
                    x0_range=x0_range,
                )
            x = inpaint(x)
        return x


def _per_entry(mask: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """A per-step (B, H) or per-entry (B, H, D) mask or weight, broadcastable against x (B, H, D)."""
    return mask if mask.ndim == x.ndim else mask[..., None]
