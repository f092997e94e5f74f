"""The Transformer memory on left-padded windows: each row's valid suffix against one block mask.

A training batch of windows of different context lengths is left-padded to one length. The memory
then encodes either each row's valid suffix with the fused kernel of an unmasked (causal) sequence
(`TransformerMemory._encode_suffixes`, what it does) or the whole window under a materialized
(B * heads, L, L) block mask (what it does for any other mask pattern). Both give the same outputs
at valid steps; this prints the time of one forward + backward of each, side by side in one run
(the fastest of --reps, as timeit does), their ratio, and the largest difference at valid steps,
for each window length given: the memory takes the suffix path on CPU from
`SUFFIX_MIN_LENGTH` steps, where the ratio crosses 1.

    python benchmarks/transformer_memory_padding.py                  # L = 101, 301, 2,600 (the 9x9 and 15x15 mazes' and BCM's windows)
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


def compare(args: argparse.Namespace, length: int) -> None:
    """Print both paths' times at window length `length`."""
    torch.manual_seed(0)
    obs_dim, action = 22, ActionSpec(False, 8)  # Blind Color Matching's observation and action sizes
    config = TransformerMemoryConfig(d_model=args.d_model, num_layers=1, num_heads=args.heads, max_len=length)
    memory = TransformerMemory(obs_dim, action, config)
    obs, acts = torch.randn(args.batch, length, obs_dim), torch.randn(args.batch, length, action.n)
    pads = torch.linspace(0, args.max_pad * length, args.batch).round().long()
    mask = torch.arange(length)[None] >= pads[:, None]

    def timed(starts_fn, min_length: int) -> tuple[float, torch.Tensor]:
        found, threshold = transformer.valid_suffix_starts, transformer.SUFFIX_MIN_LENGTH
        transformer.valid_suffix_starts, transformer.SUFFIX_MIN_LENGTH = starts_fn, min_length
        try:
            seconds = step_seconds(memory, obs, acts, mask, args.reps)
            with torch.no_grad():
                out, _ = memory.sequence(obs, acts, mask)
        finally:
            transformer.valid_suffix_starts, transformer.SUFFIX_MIN_LENGTH = found, threshold
        return seconds, out

    suffix_s, fast = timed(transformer.valid_suffix_starts, 0)  # force the suffix path
    block_s, slow = timed(lambda m: None, 0)  # force the block-mask path
    diff = (fast[mask] - slow[mask]).abs().max().item()
    print(
        f"| {length} | {suffix_s:.3f} | {block_s:.3f} | {block_s / suffix_s:.2f}x | {diff:.1e} |"
        f" {'suffix' if length >= transformer.SUFFIX_MIN_LENGTH else 'block mask'} |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--length", type=int, nargs="+", default=[101, 301, 2600], help="window lengths L")
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--d-model", type=int, default=32)
    parser.add_argument("--heads", type=int, default=4)
    parser.add_argument(
        "--max-pad", type=float, default=0.3, help="row b is left-padded by b * max_pad * L / (batch - 1)"
    )
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(
        f"Transformer memory, batch {args.batch}, d_model {args.d_model}, {args.heads} heads, left padding "
        f"0..{args.max_pad:.0%} of L, {args.threads} thread(s); forward + backward, fastest of {args.reps} (s)\n"
    )
    print("| L | valid suffixes | block mask | block / suffix | max diff | path taken |")
    print("|---:|---:|---:|---:|---:|---|")
    for length in args.length:
        compare(args, length)


if __name__ == "__main__":
    main()
