"""Distinct wall layouts per maze size and split, and the redraws the eval maps took.

    python benchmarks/maze_layouts.py [--sizes 9 11 13 15]

The paper's splits are "5,000 unique maps"; the -v0 maps are distinct as (walls, colors) pairs
but not all as wall layouts (docs/versions.md). A validation / test map whose wall layout is a
training map's is redrawn (`splits.map_seed`); the redraw column is the most any map of the split
took (splits.MAX_REDRAWS bounds it). Prints a Markdown table.
"""

from __future__ import annotations

import argparse

import numpy as np

from pomdp_plan_bench.envs.maze import splits
from pomdp_plan_bench.envs.maze.generator import generate_maze


def redraws(split: str, size: int, index: int) -> int:
    """How many redraws map `index` of an eval split took (0: its first candidate)."""
    seed = splits.map_seed(split, size, index)
    return 0 if len(seed.spawn_key) == 3 else int(seed.spawn_key[3])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[9, 11, 13, 15])
    args = parser.parse_args()
    print("| size | split | maps | distinct wall layouts | distinct (walls, colors) | most redraws |")
    print("|---|---|---|---|---|---|")
    for size in args.sizes:
        for split in splits.SPLITS:
            if split != "train" and size < splits.MIN_EVAL_SIZE:
                continue
            n = splits.split_size(split)
            maps = [splits.split_map(split, size, i) for i in range(n)]
            walls = {m.walls.tobytes() for m in maps}
            full = {(m.walls.tobytes(), m.colors.tobytes()) for m in maps}
            most = "-" if split == "train" else str(max(redraws(split, size, i) for i in range(n)))
            print(f"| {size} | {split} | {n} | {len(walls)} | {len(full)} | {most} |", flush=True)
    # The generator itself for the smallest sizes: how few layouts there are.
    for size in (5, 7):
        layouts = {generate_maze(np.random.default_rng(s), size).walls.tobytes() for s in range(5000)}
        print(f"| {size} | (5,000 seeds) | 5000 | {len(layouts)} | - | - |")


if __name__ == "__main__":
    main()
