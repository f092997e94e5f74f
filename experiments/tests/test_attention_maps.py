"""The attention-map analysis (experiments/attention_maps.py): the maps it recomputes are the layers' own."""

from __future__ import annotations

import torch
from attention_maps import capture

from pomdiffuser.layers import ActionSpec
from pomdiffuser.memory.transformer import TransformerMemory, TransformerMemoryConfig


def reference_maps(memory: TransformerMemory, obs, acts, mask) -> list[torch.Tensor]:
    """Each layer's attention from nn.MultiheadAttention itself (need_weights=True), hooked on the real call."""
    maps = []
    for layer in memory.encoder.layers:
        forward = layer.self_attn.forward

        def weights(*args, _forward=forward, **kwargs):
            kwargs.update(need_weights=True, average_attn_weights=False)
            out, w = _forward(*args, **kwargs)
            maps.append(w.detach())
            return out, w

        layer.self_attn.forward = weights
    memory.train()  # the fused inference path of nn.TransformerEncoderLayer would skip self_attn.forward
    memory(obs, acts, mask)
    return maps


def test_recomputed_attention_equals_the_layers_weights():
    torch.manual_seed(0)
    cfg = TransformerMemoryConfig(d_model=16, num_layers=2, num_heads=4, max_len=12)
    memory = TransformerMemory(3, ActionSpec(True, 4), cfg).eval()
    obs, acts = torch.randn(2, 12, 3), torch.randint(0, 4, (2, 12))
    mask = torch.ones(2, 12, dtype=torch.bool)
    maps, handles = capture(memory)
    with torch.no_grad():
        memory(obs, acts, mask)
    for h in handles:
        h.remove()
    expected = reference_maps(memory, obs, acts, mask)
    assert len(maps) == len(expected) == 2
    for got, want in zip(maps, expected):
        assert got.shape == (2, 4, 12, 12)
        torch.testing.assert_close(got, want, atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(got.sum(-1), torch.ones(2, 4, 12))  # rows are distributions
        assert bool((got.triu(1) == 0).all())  # causal: no step attends to a later one
