"""The fixed maze splits: sizes, seeds, disjointness of eval maps from training maps."""
import numpy as np
import pytest

from pomdp_plan_bench.envs.maze.generator import generate_maze
from pomdp_plan_bench.envs.maze.splits import (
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
