"""The fixed maze splits: sizes, seeds, disjointness of eval maps from training maps."""

import gymnasium as gym
import numpy as np
import pytest

import pomdp_plan_bench  # noqa: F401  (registers the ids)
from pomdp_plan_bench.envs.maze import splits
from pomdp_plan_bench.envs.maze.generator import MAX_SIZE, generate_maze
from pomdp_plan_bench.envs.maze.splits import (
    MIN_EVAL_SIZE,
    SPLIT_SIZES,
    map_index_for_seed,
    map_seed,
    map_seeds,
    split_map,
    split_size,
)
from pomdp_plan_bench.errors import InvalidEnvArgument


def test_split_sizes_match_the_paper():
    assert SPLIT_SIZES == {"train": 5000, "validation": 100, "test": 100}
    assert [split_size(s) for s in ("train", "validation", "test")] == [5000, 100, 100]
    assert map_index_for_seed("train", 5003) == 3 and map_index_for_seed("test", 250) == 50


def test_map_is_generated_from_its_seed():
    for split, index in (("train", 0), ("train", 4999), ("validation", 7), ("test", 99)):
        expected = generate_maze(np.random.default_rng(map_seed(split, 9, index)), 9)
        assert split_map(split, 9, index) == expected


@pytest.mark.integration  # over a few seconds: out of the unit tier
@pytest.mark.parametrize("size", [9, 15])
def test_no_validation_or_test_maze_equals_a_training_maze(size):
    train = [split_map("train", size, i) for i in range(SPLIT_SIZES["train"])]
    train_full = {(m.walls.tobytes(), m.colors.tobytes()) for m in train}
    train_walls = {m.walls.tobytes() for m in train}
    for split in ("validation", "test"):
        maps = [split_map(split, size, i) for i in range(SPLIT_SIZES[split])]
        assert all((m.walls.tobytes(), m.colors.tobytes()) not in train_full for m in maps)
        assert all(m.walls.tobytes() not in train_walls for m in maps)  # not even with other colors
        assert len({(m.walls.tobytes(), m.colors.tobytes()) for m in maps}) == len(maps)
    seeds = {s.spawn_key for split in ("train", "validation", "test") for s in map_seeds(split, size)}
    assert len(seeds) == sum(SPLIT_SIZES.values())  # disjoint streams


def test_bad_split_and_index_raise():
    with pytest.raises(InvalidEnvArgument, match="split='dev'"):
        split_size("dev")
    with pytest.raises(InvalidEnvArgument, match="index=100"):
        map_seed("test", 9, 100)
    with pytest.raises(InvalidEnvArgument):
        split_size(None)


@pytest.mark.parametrize("size", [5, 7])
@pytest.mark.parametrize("split", ["validation", "test"])
def test_eval_split_of_a_too_small_maze_fails_fast_naming_the_fix(size, split):
    # 5x5 has a single wall layout, so no test map can avoid the training maps: this looped forever.
    with pytest.raises(InvalidEnvArgument, match=f"size >= {MIN_EVAL_SIZE}"):
        gym.make("pomdp_plan_bench:MemoryMaze2D-9x9-v2", size=size, split=split)
    with pytest.raises(InvalidEnvArgument, match=f"size >= {MIN_EVAL_SIZE}"):
        gym.make_vec("MemoryMaze2D-9x9-v2", num_envs=2, vectorization_mode="vector_entry_point", size=size, split=split)
    with pytest.raises(InvalidEnvArgument, match=f"size >= {MIN_EVAL_SIZE}"):
        map_seed(split, size, 0)
    for ok in ("train", None):  # the training split and procedural maps still work at this size
        gym.make("MemoryMaze2D-9x9-v2", size=size, split=ok).reset(seed=0)


def test_redraws_are_bounded(monkeypatch):
    # Every candidate is a training layout: map_seed gives up after MAX_REDRAWS instead of looping.
    monkeypatch.setattr(splits, "_train_walls", lambda size: _AllLayouts())
    monkeypatch.setattr(splits, "MAX_REDRAWS", 5)
    splits.map_seed.cache_clear()
    try:
        with pytest.raises(InvalidEnvArgument, match="5 redraws"):
            map_seed("test", 9, 3)
    finally:
        splits.map_seed.cache_clear()


class _AllLayouts:
    def __contains__(self, item: object) -> bool:
        return True


@pytest.mark.parametrize("size", [MAX_SIZE + 2, 101, 10_001])
def test_sizes_above_the_documented_maximum_raise(size):
    with pytest.raises(InvalidEnvArgument, match=f"size={size}.*{MAX_SIZE}"):
        gym.make("MemoryMaze2D-9x9-v2", size=size, split=None)


def test_the_largest_size_resets():
    env = gym.make("MemoryMaze2D-9x9-v2", size=MAX_SIZE, split=None, burn_in=10)
    obs, _ = env.reset(seed=0)
    assert obs["view"].shape == (3, 3, 3)


@pytest.mark.integration  # over a few seconds: out of the unit tier
@pytest.mark.parametrize("size", [9, 11])
def test_training_maps_are_distinct_layouts_apart_from_the_eval_maps(size):
    train = [split_map("train", size, i) for i in range(SPLIT_SIZES["train"])]
    walls = {m.walls.tobytes() for m in train}
    assert len(walls) == SPLIT_SIZES["train"]  # the paper's "5,000 unique maps", as wall layouts
    for split in ("validation", "test"):
        assert not {split_map(split, size, i).walls.tobytes() for i in range(SPLIT_SIZES[split])} & walls
    if size == 9:  # the first candidates of the 9x9 keys repeat layouts: 551 maps took a redraw
        assert sum(len(map_seed("train", 9, i).spawn_key) == 4 for i in range(SPLIT_SIZES["train"])) == 551


@pytest.mark.parametrize("size", [5, 7])
def test_below_9x9_the_training_maps_are_the_first_candidates(size):
    # a 5x5 maze has one wall layout and a 7x7 a few hundred: 5,000 distinct ones cannot be drawn
    assert all(len(map_seed("train", size, i).spawn_key) == 3 for i in range(20))
    gym.make("MemoryMaze2D-9x9-v2", size=size).reset(seed=0)
    gym.make("MemoryMaze2D-9x9-v2", size=size, split=None).reset(seed=0)
