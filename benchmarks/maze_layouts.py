"""Distinct wall layouts per maze size and split, and the redraws the eval maps took.

    python benchmarks/maze_layouts.py [--sizes 9 11 13 15]

The paper's splits are "5,000 unique maps"; the map version 0 maps (the -v0 ids) are distinct as
(walls, colors) pairs but not all as wall layouts, and map version 1 (the 9x9 -v1 ids) redraws the
repeats (docs/versions.md). A validation / test map whose wall layout is a training map's is redrawn
(`splits.map_seed`); the redraw column is the most any map of the split took (splits.MAX_REDRAWS
bounds it), and "as v0" how many maps equal the map version 0 map of the same index. Prints a
Markdown table.
"""

from __future__ import annotations

import argparse

import numpy as np

from pomdp_plan_bench.envs.maze import splits
from pomdp_plan_bench.envs.maze.generator import generate_maze


def redraws(split: str, size: int, index: int, map_version: int) -> int:
    """How many redraws map `index` of a split took (0: its first candidate)."""
    seed = splits.map_seed(split, size, index, map_version)
    return 0 if len(seed.spawn_key) == 3 else int(seed.spawn_key[3])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[9, 11, 13, 15])
    args = parser.parse_args()
    print(
        "| size | map version | split | maps | distinct wall layouts | distinct (walls, colors) | most redraws | as v0 |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for size in args.sizes:
        for version in splits.MAP_VERSIONS:
            for split in splits.SPLITS:
                if (split != "train" or version >= 1) and size < splits.MIN_EVAL_SIZE:
                    continue
                n = splits.split_size(split)
                maps = [splits.split_map(split, size, i, version) for i in range(n)]
                walls = {m.walls.tobytes() for m in maps}
                full = {(m.walls.tobytes(), m.colors.tobytes()) for m in maps}
                most = max(redraws(split, size, i, version) for i in range(n))
                same = sum(m == splits.split_map(split, size, i, 0) for i, m in enumerate(maps))
                row = [size, version, split, n, len(walls), len(full), most, same]
                print("| " + " | ".join(str(c) for c in row) + " |", flush=True)
    # The generator itself for the smallest sizes: how few layouts there are.
    for size in (5, 7):
        layouts = {generate_maze(np.random.default_rng(s), size).walls.tobytes() for s in range(5000)}
        print(f"| {size} | - | (5,000 seeds) | 5000 | {len(layouts)} | - | - | - |")


if __name__ == "__main__":
    main()
