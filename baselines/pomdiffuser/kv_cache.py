"""Incremental decoding of a causal, pre-norm `nn.TransformerEncoder`: one token at a time over cached keys and values.

Rolling a plan out step by step re-reads the whole window at every step without it (O(H·(L+H)²) per
plan); with it each new token costs one attention row (O((L+H)·d) per layer). The layers' own
weights are used, so `prefill` then `step` equals the encoder's forward under a causal mask
(`tests/baselines/test_kv_cache.py`).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class CachedEncoder:
    """Keys and values of every layer of `encoder` for the tokens seen so far (batch-first, pre-norm, GELU)."""

    def __init__(self, encoder: nn.TransformerEncoder) -> None:
        for layer in encoder.layers:
            if not (layer.norm_first and layer.self_attn.batch_first and layer.activation is F.gelu):
                raise ValueError("CachedEncoder needs batch-first, pre-norm (norm_first) GELU encoder layers.")
        if encoder.norm is not None:
            raise ValueError("CachedEncoder does not apply a final encoder norm; build the encoder without one.")
        self.layers = list(encoder.layers)
        self.keys: list[torch.Tensor] = []
        self.values: list[torch.Tensor] = []
        self.valid = torch.zeros(0, 0, dtype=torch.bool)

    def prefill(self, x: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """Causal forward of x (B, T, E) with key validity (B, T); caches it and returns the outputs (B, T, E)."""
        t = x.shape[1]
        causal = torch.ones(t, t, dtype=torch.bool, device=x.device).tril()
        # a query attends to valid earlier keys and always to itself, as attention_block_mask allows
        allowed = (causal[None] & valid[:, None, :]) | torch.eye(t, dtype=torch.bool, device=x.device)[None]
        self.keys, self.values, self.valid = [], [], valid
        return self._forward(x, allowed[:, None], cache=False)

    def step(self, x_t: torch.Tensor) -> torch.Tensor:
        """The output (B, E) of one new, valid token x_t (B, E) after the cached ones; it joins the cache."""
        self.valid = torch.cat([self.valid, torch.ones_like(self.valid[:, :1])], dim=1)
        return self._forward(x_t[:, None], self.valid[:, None, None, :], cache=True)[:, 0]

    def _forward(self, x: torch.Tensor, allowed: torch.Tensor, cache: bool) -> torch.Tensor:
        for i, layer in enumerate(self.layers):
            attn = layer.self_attn
            heads = attn.num_heads
            b, t, e = x.shape
            q, k, v = F.linear(layer.norm1(x), attn.in_proj_weight, attn.in_proj_bias).chunk(3, dim=-1)
            q, k, v = (y.reshape(b, t, heads, e // heads).transpose(1, 2) for y in (q, k, v))
            if cache:
                k, v = torch.cat([self.keys[i], k], dim=2), torch.cat([self.values[i], v], dim=2)
                self.keys[i], self.values[i] = k, v
            else:
                self.keys.append(k)
                self.values.append(v)
            y = F.scaled_dot_product_attention(q, k, v, attn_mask=allowed)
            x = x + attn.out_proj(y.transpose(1, 2).reshape(b, t, e))
            x = x + layer.linear2(F.gelu(layer.linear1(layer.norm2(x))))
        return x
