"""Incremental decoding with cached keys and values equals the encoder's own causal forward."""

import pytest
import torch
from torch import nn

from pomdiffuser.kv_cache import CachedEncoder
from pomdiffuser.layers import attention_block_mask


def encoder(layers=2, e=16, heads=4, **kw) -> nn.TransformerEncoder:
    torch.manual_seed(0)
    layer = nn.TransformerEncoderLayer(
        e, heads, 4 * e, dropout=0.0, activation="gelu", batch_first=True, **{"norm_first": True, **kw}
    )
    return nn.TransformerEncoder(layer, layers, enable_nested_tensor=False).eval()


@pytest.mark.parametrize("padded", [False, True])
def test_prefill_then_steps_equals_one_causal_forward(padded):
    enc = encoder()
    x = torch.randn(3, 12, 16)
    valid = torch.ones(3, 12, dtype=torch.bool)
    if padded:
        valid[1, :4] = False  # left padding of the second row
    full = enc(x, mask=attention_block_mask(valid, True, 4))
    cache = CachedEncoder(enc)
    with torch.no_grad():
        head = cache.prefill(x[:, :7], valid[:, :7])
        tail = [cache.step(x[:, t]) for t in range(7, 12)]
    got = torch.cat([head, torch.stack(tail, dim=1)], dim=1)
    keep = valid[..., None].expand_as(full)  # padded positions' outputs are junk in both
    torch.testing.assert_close(got[keep], full[keep], atol=1e-5, rtol=1e-5)


def test_it_refuses_layers_it_would_compute_differently():
    with pytest.raises(ValueError, match="pre-norm"):
        CachedEncoder(encoder(norm_first=False))
