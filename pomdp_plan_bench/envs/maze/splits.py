"""The fixed train / validation / test maps of the maze suite (paper B.2: 5,000 training maps,
100 validation and 100 test maps).

Map ``i`` of a split is ``generate_maze(np.random.default_rng(map_seed(split, size, i)), size)``.
The seeds come from disjoint SeedSequence streams: one fixed suite entropy, a spawn key
``(split, size, i)`` per map, so no two maps of any split share a stream, the lists never change
between releases, and anyone can regenerate them. A validation or test map whose wall layout equals a
training map's is redrawn (:func:`map_seed`), so no eval maze is a training maze, even with other colors;
``tests/envs/test_maze_splits.py`` proves it.

Training maps are distinct wall layouts, as the paper's "5,000 unique maps" says: training map ``i``
is the first candidate of its spawn key whose wall layout no earlier training map and no validation or
test map has. Below 9x9 (too few layouts for that) training map ``i`` is the first candidate of its key.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from pomdp_plan_bench.envs.maze.generator import MazeLayout, check_size, generate_maze
from pomdp_plan_bench.errors import InvalidEnvArgument

SPLITS: tuple[str, ...] = ("train", "validation", "test")
SPLIT_SIZES: dict[str, int] = {"train": 5000, "validation": 100, "test": 100}
# The suite's fixed root entropy; changing it changes every map of every split (a new version).
SUITE_ENTROPY = 0x2D_4D454D4F5259_4D415A45  # "2D MEMORY MAZE"
_SPLIT_KEY = {"train": 0, "validation": 1, "test": 2}
# Smallest size with validation / test maps: 5x5 has one wall layout and 7x7 a few hundred, so the
# training maps hold (nearly) all of them and no eval map outside them can be drawn.
MIN_EVAL_SIZE = 9
# Redraws of an eval map before giving up; the suite's 9x9..15x15 maps need at most 2
# (experiments/maze_layouts.py), so this bound changes none of them.
MAX_REDRAWS = 100


def check_split(split: object, env_name: str = "MemoryMaze2D") -> str | None:
    """Return `split` if it is one of SPLITS or None, else raise InvalidEnvArgument."""
    if split is not None and split not in SPLITS:
        raise InvalidEnvArgument(
            f"{env_name}: split={split!r} is not one of {SPLITS} or None; use 'train' (default), "
            f"'validation', 'test', or None for unrestricted procedural maps from the seed."
        )
    return split


def check_split_size(split: str | None, size: int, env_name: str = "MemoryMaze2D") -> None:
    """Raise InvalidEnvArgument if `split` has no maps of `size` (eval splits need size >= MIN_EVAL_SIZE)."""
    if split in ("validation", "test") and size < MIN_EVAL_SIZE:
        raise InvalidEnvArgument(
            f"{env_name}: split={split!r} has no maps of size={size}; a {size}x{size} maze has too few distinct "
            f"wall layouts for {split} maps that are not training maps. Use size >= {MIN_EVAL_SIZE}, or "
            f"split='train' or split=None at this size."
        )


def split_size(split: str) -> int:
    """Number of maps in `split` ('train': 5000, 'validation': 100, 'test': 100)."""
    check_split(split)
    if split is None:
        raise InvalidEnvArgument("split_size: split=None has no fixed maps; use 'train', 'validation' or 'test'.")
    return SPLIT_SIZES[split]


def _candidate_seed(split: str, size: int, index: int, attempt: int) -> np.random.SeedSequence:
    key = (_SPLIT_KEY[split], size, index) if attempt == 0 else (_SPLIT_KEY[split], size, index, attempt)
    return np.random.SeedSequence(SUITE_ENTROPY, spawn_key=key)


def _walls(seed: np.random.SeedSequence, size: int) -> bytes:
    return generate_maze(np.random.default_rng(seed), size).walls.tobytes()


@lru_cache(maxsize=4)
def _train_walls(size: int) -> frozenset[bytes]:
    """The wall layouts of every training key's first candidate of `size` (0.5 s for 9x9, 2 s for 15x15, once a
    process): the eval maps avoid these, and the distinct training maps start from them."""
    return frozenset(_walls(_candidate_seed("train", size, i, 0), size) for i in range(SPLIT_SIZES["train"]))


@lru_cache(maxsize=4)
def _distinct_train_seeds(size: int) -> tuple[np.random.SeedSequence, ...]:
    """The training map seeds: map i's first candidate whose wall layout is neither an earlier
    training map's nor a validation or test map's (about 2 s for 9x9, once a process)."""
    seen = {
        _walls(map_seed(split, size, i), size) for split in ("validation", "test") for i in range(SPLIT_SIZES[split])
    }
    seeds = []
    for index in range(SPLIT_SIZES["train"]):
        for attempt in range(MAX_REDRAWS + 1):
            seed = _candidate_seed("train", size, index, attempt)
            walls = _walls(seed, size)
            if walls not in seen:
                break
        else:
            raise InvalidEnvArgument(
                f"map_seed: training map {index} of size {size} still repeated a wall layout after "
                f"{MAX_REDRAWS} redraws; use split=None at this size."
            )
        seen.add(walls)
        seeds.append(seed)
    return tuple(seeds)


@lru_cache(maxsize=16384)
def map_seed(split: str, size: int, index: int) -> np.random.SeedSequence:
    """The SeedSequence that generates map `index` of `split` for mazes of `size`.

    Training map i uses the first spawn key (0, size, i[, attempt]) whose wall layout no earlier
    training map and no validation or test map has (below 9x9: (0, size, i)). Validation / test map i
    uses (k, size, i), or, if that maze's wall layout equals a training key's first candidate, the
    first (k, size, i, attempt) that does not: small mazes (9x9) repeat layouts often enough that,
    without this, an eval maze could be a memorized training maze with other colors.
    """
    n = split_size(split)
    size = check_size(size)
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < n:
        raise InvalidEnvArgument(
            f"map_seed: index={index!r} is outside split {split!r}; expected an int 0 <= index < {n}."
        )
    index = int(index)
    check_split_size(split, size, "map_seed")
    if split == "train":
        if size >= MIN_EVAL_SIZE:
            return _distinct_train_seeds(size)[index]
        return _candidate_seed(split, size, index, 0)
    train = _train_walls(size)
    for attempt in range(MAX_REDRAWS + 1):
        seed = _candidate_seed(split, size, index, attempt)
        if generate_maze(np.random.default_rng(seed), size).walls.tobytes() not in train:
            return seed
    raise InvalidEnvArgument(
        f"map_seed: {split} map {index} of size {size} still had a training map's wall layout "
        f"after {MAX_REDRAWS} redraws; this size has too few distinct layouts for a {split} "
        f"split. Use split=None at this size."
    )


def map_seeds(split: str, size: int) -> list[np.random.SeedSequence]:
    """Every map seed of `split` for `size`, in map order (the data and scoring code use these)."""
    return [map_seed(split, size, i) for i in range(split_size(split))]


def map_index_for_seed(split: str, seed: int) -> int:
    """The map a `reset(seed=seed)` uses in `split`: ``seed % split_size(split)``."""
    return int(seed) % split_size(split)


@lru_cache(maxsize=8192)
def split_map(split: str, size: int, index: int) -> MazeLayout:
    """Map `index` of `split` (cached; the layout's arrays are read-only).

    The first validation or test map of a size generates every training map of that size once, to
    keep the splits' wall layouts disjoint (see :func:`map_seed`).
    """
    return generate_maze(np.random.default_rng(map_seed(split, size, index)), size)
