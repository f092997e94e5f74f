"""Distinct wall layouts per maze size and split, and the redraws the maps took.

    python experiments/maze_layouts.py [--sizes 9 11 13 15]

The paper's splits are "5,000 unique maps": a training map whose wall layout repeats an earlier
training map's or an eval map's is redrawn, and a validation / test map whose wall layout is a
training key's first candidate is redrawn (`splits.map_seed`). The redraw column is the most any map
of the split took (splits.MAX_REDRAWS bounds it). Prints a Markdown table.
"""

from __future__ import annotations

import argparse

import numpy as np

from pomdp_plan_bench.envs.maze import splits
from pomdp_plan_bench.envs.maze.generator import generate_maze


def redraws(split: str, size: int, index: int) -> int:
    """How many redraws map `index` of a split took (0: its first candidate)."""
    seed = splits.map_seed(split, size, index)
    return 0 if len(seed.spawn_key) == 3 else int(seed.spawn_key[3])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[9, 11, 13, 15])
    args = parser.parse_args()
    print("| size | split | maps | distinct wall layouts | distinct (walls, colors) | most redraws | redrawn |")
    print("|---|---|---|---|---|---|---|")
    for size in args.sizes:
        for split in splits.SPLITS:
            n = splits.split_size(split)
            maps = [splits.split_map(split, size, i) for i in range(n)]
            walls = {m.walls.tobytes() for m in maps}
            full = {(m.walls.tobytes(), m.colors.tobytes()) for m in maps}
            counts = [redraws(split, size, i) for i in range(n)]
            row = [size, split, n, len(walls), len(full), max(counts), sum(c > 0 for c in counts)]
            print("| " + " | ".join(str(c) for c in row) + " |", flush=True)
    # The generator itself for the smallest sizes: how few layouts there are.
    for size in (5, 7):
        layouts = {generate_maze(np.random.default_rng(s), size).walls.tobytes() for s in range(5000)}
        print(f"| {size} | (5,000 seeds) | 5000 | {len(layouts)} | - | - | - |")


if __name__ == "__main__":
    main()
