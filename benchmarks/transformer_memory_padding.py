"""The Transformer memory on left-padded windows: each row's valid suffix against one block mask.

A training batch of windows of different context lengths is left-padded to one length. The memory
then encodes either each row's valid suffix with the fused kernel of an unmasked (causal) sequence
(`TransformerMemory._encode_suffixes`, what it does) or the whole window under a materialized
(B * heads, L, L) block mask (what it does for any other mask pattern). Both give the same outputs
at valid steps; this prints the time of one forward + backward of each, side by side in one run
(the fastest of --reps, as timeit does), their ratio, and the largest difference at valid steps.

    python benchmarks/transformer_memory_padding.py                  # L = 2,600, Blind Color Matching's window
    python benchmarks/transformer_memory_padding.py --length 1024 --reps 5
"""

from __future__ import annotations

import argparse
import time

import torch

import pomdiffuser.memory.transformer as transformer
from pomdiffuser.layers import ActionSpec
from pomdiffuser.memory.transformer import TransformerMemory, TransformerMemoryConfig


def step_seconds(
    memory: TransformerMemory, obs: torch.Tensor, acts: torch.Tensor, mask: torch.Tensor, reps: int
) -> float:
    """The fastest forward + backward of the memory over `reps` runs."""
    best = float("inf")
    for _ in range(reps):
        memory.zero_grad(set_to_none=True)
        start = time.perf_counter()
        out, _ = memory.sequence(obs, acts, mask)
        out[mask].sum().backward()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--length", type=int, default=2600, help="window length L")
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--d-model", type=int, default=32)
    parser.add_argument("--heads", type=int, default=4)
    parser.add_argument("--max-pad", type=int, default=800, help="row b is left-padded by b * max_pad / (batch - 1)")
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    obs_dim, action = 22, ActionSpec(False, 8)  # Blind Color Matching's observation and action sizes
    config = TransformerMemoryConfig(d_model=args.d_model, num_layers=1, num_heads=args.heads, max_len=args.length)
    memory = TransformerMemory(obs_dim, action, config)
    obs, acts = torch.randn(args.batch, args.length, obs_dim), torch.randn(args.batch, args.length, action.n)
    pads = torch.linspace(0, args.max_pad, args.batch).round().long()
    mask = torch.arange(args.length)[None] >= pads[:, None]

    suffix_s = step_seconds(memory, obs, acts, mask, args.reps)
    with torch.no_grad():
        fast, _ = memory.sequence(obs, acts, mask)
    found = transformer.valid_suffix_starts
    transformer.valid_suffix_starts = lambda m: None  # force the block-mask path
    try:
        block_s = step_seconds(memory, obs, acts, mask, args.reps)
        with torch.no_grad():
            slow, _ = memory.sequence(obs, acts, mask)
    finally:
        transformer.valid_suffix_starts = found
    diff = (fast[mask] - slow[mask]).abs().max().item()
    print(
        f"Transformer memory, L={args.length}, batch {args.batch}, d_model {args.d_model}, {args.heads} heads, "
        f"left padding 0..{args.max_pad}, {args.threads} thread(s); forward + backward, fastest of {args.reps}"
    )
    print(f"  valid suffixes, fused kernel   {suffix_s:8.3f} s")
    print(f"  block mask (B*heads, L, L)     {block_s:8.3f} s")
    print(f"  ratio block / suffix           {block_s / suffix_s:8.2f}x")
    print(f"  max |difference| at valid steps {diff:.2e}")


if __name__ == "__main__":
    main()
