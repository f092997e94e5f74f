"""The 192 Blind Color Matching configurations, the train/test split and inference over them (pure).

Six spots lie on a hexagon around the robot, numbered 0..5 counter-clockwise; spots ``s`` and
``(s +- 1) % 6`` are neighbours. Three spots hold cubes, the other three hold floor tiles, and the
cubes and the tiles are coloured red, green and blue (one of each). The paper's rule: *a cube is
never on a spot adjacent to the tile of its own colour*. Read literally (choose the 3 cube spots,
C(6,3) = 20 ways; colour the cubes, 3! = 6; colour the tiles, 3! = 6; 720 layouts in all; keep those
where no cube neighbours its own tile) it leaves exactly 192, the paper's count, so no other reading
is needed.

A spot's *content* is one integer: ``c`` (0 red, 1 green, 2 blue) for a cube of colour c, ``3 + c``
for a tile of colour c. What the robot senses at a spot is that content (a cube shows its colour, a
bare spot under a cube shows "no tile"), so inference is filtering the 192 contents.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from pomdp_plan_bench.errors import InvalidEnvArgument

N_SPOTS = 6
COLORS: tuple[str, ...] = ("red", "green", "blue")
N_CONFIGURATIONS = 192
# The split is a fixed permutation of the enumeration (seeded once, never per episode), so train
# and test never overlap and every install sees the same split.
SPLIT_SEED = 20240
N_TEST = 32
N_TRAIN = N_CONFIGURATIONS - N_TEST  # 160
SPLITS: tuple[str, ...] = ("train", "test", "all")


def adjacent(a: int, b: int) -> bool:
    """True when spots a and b are hexagon neighbours."""
    return (a - b) % N_SPOTS in (1, N_SPOTS - 1)


@dataclass(frozen=True)
class Configuration:
    """One layout: cube i (i = 0..2, ordered by spot) has colour ``cube_colors[i]`` at spot ``cube_spots[i]``."""

    cube_spots: tuple[int, int, int]
    cube_colors: tuple[int, int, int]
    tile_spots: tuple[int, int, int]
    tile_colors: tuple[int, int, int]

    @property
    def contents(self) -> tuple[int, ...]:
        """(6,) per spot: cube colour c, or 3 + tile colour c."""
        out = [0] * N_SPOTS
        for spot, color in zip(self.cube_spots, self.cube_colors):
            out[spot] = color
        for spot, color in zip(self.tile_spots, self.tile_colors):
            out[spot] = 3 + color
        return tuple(out)

    def tile_spot_of(self, color: int) -> int:
        """The spot of the tile of `color`."""
        return self.tile_spots[self.tile_colors.index(color)]

    @property
    def targets(self) -> tuple[int, int, int]:
        """target spot (a tile) of cube i."""
        return tuple(self.tile_spot_of(c) for c in self.cube_colors)  # type: ignore[return-value]

    @property
    def moves(self) -> tuple[tuple[int, int], ...]:
        """((cube spot, tile spot), ...) : what solving this configuration takes."""
        return tuple(zip(self.cube_spots, self.targets))

    def is_valid(self) -> bool:
        """The paper's rule: no cube on a spot adjacent to the tile of its own colour."""
        return not any(adjacent(s, t) for s, t in self.moves)


@lru_cache(maxsize=1)
def enumerate_configurations() -> tuple[Configuration, ...]:
    """Every valid configuration, in a fixed lexicographic order (cube spots, cube colours, tile colours)."""
    out = []
    for cube_spots in itertools.combinations(range(N_SPOTS), 3):
        tile_spots = tuple(s for s in range(N_SPOTS) if s not in cube_spots)
        for cube_colors in itertools.permutations(range(3)):
            for tile_colors in itertools.permutations(range(3)):
                config = Configuration(cube_spots, cube_colors, tile_spots, tile_colors)  # type: ignore[arg-type]
                if config.is_valid():
                    out.append(config)
    return tuple(out)


@lru_cache(maxsize=4)
def _split(split: str) -> tuple[int, ...]:
    order = np.random.default_rng(SPLIT_SEED).permutation(len(enumerate_configurations()))
    if split == "train":
        chosen = order[N_TEST:]
    elif split == "test":
        chosen = order[:N_TEST]
    else:
        chosen = order
    return tuple(int(i) for i in np.sort(chosen))


def split_indices(split: str) -> tuple[int, ...]:
    """Indices into enumerate_configurations() of a split: "train" (160), "test" (32) or "all" (192)."""
    if split not in SPLITS:
        raise InvalidEnvArgument(
            f"BlindColorMatching: split={split!r} is not one of {SPLITS}; use 'train' (160 configurations, the default), 'test' (32, disjoint from train) or 'all'."
        )
    return _split(split)


@lru_cache(maxsize=1)
def _contents_table() -> np.ndarray:
    return np.array([c.contents for c in enumerate_configurations()], dtype=np.int8)  # (192, 6)


def consistent_indices(facts: Mapping[int, int], among: Sequence[int] | np.ndarray | None = None) -> np.ndarray:
    """Indices of the configurations whose content at each sensed spot equals `facts[spot]`."""
    table = _contents_table()
    idx = np.arange(len(table)) if among is None else np.asarray(among, dtype=np.int64)
    keep = np.ones(len(idx), dtype=bool)
    for spot, content in facts.items():
        keep &= table[idx, spot] == content
    return idx[keep]


def determined_moves(indices: Iterable[int]) -> tuple[tuple[int, int], ...] | None:
    """The moves shared by every configuration in `indices`, or None while they still differ."""
    configs = enumerate_configurations()
    moves = {configs[i].moves for i in indices}
    return next(iter(moves)) if len(moves) == 1 else None


def informative_spots(indices: Sequence[int] | np.ndarray, visited: Iterable[int] = ()) -> list[int]:
    """Unvisited spots whose content still differs among the configurations in `indices`."""
    table = _contents_table()[np.asarray(indices, dtype=np.int64)]
    seen = set(visited)
    return [s for s in range(N_SPOTS) if s not in seen and len(np.unique(table[:, s])) > 1]
