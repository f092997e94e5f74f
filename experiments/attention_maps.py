"""The attention maps of a Transformer memory over the context (paper section 5.6, Table 4).

    python experiments/attention_maps.py --checkpoint H784=baselines/checkpoints/smnist-1.5k-tf-x0.pt \
        --env SMNIST-v0 --episodes 20 --threshold 0.01 --out docs/img/smnist-attention.png

For each checkpoint (a POMDiffuser with `memory = "transformer"`) and each test episode i (the
`--env`'s `reset(seed=i)` on the test split, as `pomdp-bench score` plays it), the agent plans once
from the burn-in while every memory layer's self-attention over the context is recomputed from that
layer's input (the layers' own weights and masks; PyTorch's fused kernels never form the map). The
table gives, per layer, the share of the causal attention entries above `--threshold` (the
statistic of Table 4: how much of the context the belief attends to strongly), head- and
episode-averaged, with its standard error over episodes, beside the share a uniform causal
attention would have (each step 1/(t+1) on each of its t+1 past steps), and where the current step's attention
goes: the share of its mass on the first and on the second half of the context (on SMNIST, digit
x1 and digit x2). With `--lag N`, also the attention each step t >= N gives to step t - N, averaged
over those steps, beside the uniform 1/(t+1): on SMNIST with N = 784, how much a second-digit pixel
attends to the same pixel of the first digit, which a memory must do to carry the first digit to
the tokens the carry rows' planner reads.

The figure has one row per checkpoint: each layer's head-averaged map of the first episode (log
scale), then the current step's attention over the context laid out as the two observed digits when
the context is two square images (SMNIST), else as one strip. Figures, not assertions.

Section 5.6 compares models trained with different plan horizons; train one checkpoint per horizon
(`[data] horizon`) and pass them all, labelled, to compare them side by side.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from torch import nn

import pomdp_plan_bench  # noqa: F401  (registers the envs)
from pomdiffuser.agent import load
from pomdiffuser.memory.transformer import TransformerMemory
from pomdp_plan_bench.errors import InvalidArgument


@dataclass(frozen=True)
class EpisodeAttention:
    """One episode's statistics, per layer."""

    share_above: list[float]  # share of causal entries above the threshold
    first_half: list[float]  # the current step's attention mass on the first half of the context
    maps: list[np.ndarray]  # (L, L) head-averaged maps
    uniform_share: float  # the share above the threshold if every step attended uniformly to its past
    lag_mass: list[float]  # the mean attention of step t on step t - lag (nan without a lag)
    uniform_lag_mass: float  # the same for uniform causal attention


def layer_attention(layer: nn.TransformerEncoderLayer, x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """(B, heads, L, L) softmax attention of one pre-norm encoder layer on its input x (B, L, E)."""
    attn = layer.self_attn
    h = layer.norm1(x) if layer.norm_first else x
    e, heads = attn.embed_dim, attn.num_heads
    q, k, _ = nn.functional.linear(h, attn.in_proj_weight, attn.in_proj_bias).split(e, dim=-1)
    bsz, length, _ = x.shape
    q = q.reshape(bsz, length, heads, e // heads).transpose(1, 2)
    k = k.reshape(bsz, length, heads, e // heads).transpose(1, 2)
    scores = q @ k.transpose(-1, -2) / math.sqrt(e // heads)
    if mask is not None:
        m = mask.reshape(bsz, -1, length, length) if mask.dim() == 3 else mask
        scores = scores.masked_fill(m.bool(), float("-inf")) if m.dtype == torch.bool else scores + m
    return scores.softmax(-1)


def capture(memory: TransformerMemory) -> tuple[list[torch.Tensor], list[torch.utils.hooks.RemovableHandle]]:
    """Hooks that append each layer's attention (B, heads, L, L) to the returned list on every forward."""
    maps: list[torch.Tensor] = []

    def hook(layer: nn.Module, args: tuple, kwargs: dict) -> None:
        x = args[0]
        mask = kwargs.get("src_mask", args[1] if len(args) > 1 else None)
        if mask is None and kwargs.get("is_causal"):
            mask = nn.Transformer.generate_square_subsequent_mask(x.shape[1], device=x.device)
        with torch.no_grad():
            maps.append(layer_attention(layer, x, mask))

    handles = [layer.register_forward_pre_hook(hook, with_kwargs=True) for layer in memory.encoder.layers]
    return maps, handles


def episode_attention(env: gym.Env, agent, seed: int, threshold: float, lag: int = 0) -> EpisodeAttention:
    memory = agent.model.memory
    layers = len(memory.encoder.layers)
    maps, handles = capture(memory)
    try:
        obs, info = env.reset(seed=seed)
        agent.reset(seed)
        agent.plan(info["context"], obs, None)
    finally:
        for h in handles:
            h.remove()
    first = [m[0] for m in maps[:layers]]  # the first memory pass holds the burn-in; (heads, L, L)
    length = first[0].shape[-1]
    causal = torch.ones(length, length, dtype=torch.bool).tril()
    half = (length - 1) // 2  # the current step is the last; the context before it splits in two
    uniform = float((1.0 / causal.sum(-1, keepdim=True).expand(length, length))[causal].gt(threshold).float().mean())
    steps = torch.arange(lag, length)
    uniform_lag = float((1.0 / (steps + 1).float()).mean()) if 0 < lag < length else math.nan
    shares, halves, means, lags = [], [], [], []
    for m in first:
        shares.append(float((m[:, causal] > threshold).float().mean()))
        last = m[:, -1, :-1].mean(0)
        halves.append(float(last[:half].sum() / last.sum()))
        means.append(m.mean(0).numpy())
        lags.append(float(m.mean(0)[steps, steps - lag].mean()) if 0 < lag < length else math.nan)
    return EpisodeAttention(shares, halves, means, uniform, lags, uniform_lag)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", action="append", required=True, metavar="LABEL=PATH")
    p.add_argument("--env", default="SMNIST-v0", help="the env id the checkpoints were trained for")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--threshold", type=float, default=0.01)
    p.add_argument("--lag", type=int, default=0, help="also report the attention of step t on step t - LAG")
    p.add_argument("--out", default="attention.png")
    args = p.parse_args()
    rows = []
    for spec in args.checkpoint:
        label, _, path = spec.partition("=")
        agent = load(None, Path(path), seed=0)
        if not isinstance(getattr(agent.model, "memory", None), TransformerMemory):
            raise InvalidArgument(f"{path}: not a POMDiffuser with a Transformer memory; attention maps need one.")
        env = gym.make(f"pomdp_plan_bench:{args.env}", split="test")
        eps = [episode_attention(env, agent, i, args.threshold, args.lag) for i in range(args.episodes)]
        rows.append((label, eps))
        for layer in range(len(eps[0].share_above)):
            share = np.array([e.share_above[layer] for e in eps])
            first = np.array([e.first_half[layer] for e in eps])
            se = lambda x: x.std(ddof=1) / math.sqrt(len(x)) if len(x) > 1 else float("nan")  # noqa: E731
            print(
                f"{label:12s} layer {layer}: share of attention > {args.threshold:g}: "
                f"{share.mean():.4f} ± {se(share):.4f} (uniform causal attention: {eps[0].uniform_share:.4f}); current step's mass on the first half of "
                f"the context: {first.mean():.3f} ± {se(first):.3f}  ({len(eps)} episodes)"
            )
            if args.lag:
                lag = np.array([e.lag_mass[layer] for e in eps])
                print(
                    f"{label:12s} layer {layer}: attention of step t on step t - {args.lag}: {lag.mean():.5f} ± "
                    f"{se(lag):.5f} (uniform causal attention: {eps[0].uniform_lag_mass:.5f})"
                )
    figure(rows, Path(args.out))


def figure(rows: list, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    layers = len(rows[0][1][0].maps)
    fig, axes = plt.subplots(len(rows), layers + 2, figsize=(2.6 * (layers + 2), 2.8 * len(rows)), squeeze=False)
    for r, (label, eps) in enumerate(rows):
        maps = eps[0].maps
        for layer, m in enumerate(maps):
            ax = axes[r, layer]
            im = ax.imshow(np.log10(m + 1e-6), cmap="magma", vmin=-6, vmax=0, interpolation="nearest")
            fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label="log10 attention")
            ax.set_title(f"{label}: layer {layer}", fontsize=9)
            ax.set_xlabel("key step", fontsize=8)
            ax.set_ylabel("query step", fontsize=8)
            ax.tick_params(labelsize=7)
        last = maps[-1][-1, :-1]
        side = math.isqrt(len(last) // 2)
        images = [last[: side * side], last[side * side : 2 * side * side]] if 2 * side * side == len(last) else [last]
        for k in range(2):
            ax = axes[r, layers + k]
            if k < len(images):
                img = images[k].reshape(side, side) if len(images) == 2 else images[k][None]
                ax.imshow(img, cmap="viridis", aspect="auto" if len(images) == 1 else "equal")
                ax.set_title(
                    f"current step → {'x1' if k == 0 else 'x2'}" if len(images) == 2 else "current step", fontsize=9
                )
            ax.axis("off")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
