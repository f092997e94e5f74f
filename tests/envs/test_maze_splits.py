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
        gym.make("pomdp_plan_bench:MemoryMaze2D-9x9-v0", size=size, split=split)
    with pytest.raises(InvalidEnvArgument, match=f"size >= {MIN_EVAL_SIZE}"):
        gym.make_vec("MemoryMaze2D-9x9-v0", num_envs=2, vectorization_mode="vector_entry_point", size=size, split=split)
    with pytest.raises(InvalidEnvArgument, match=f"size >= {MIN_EVAL_SIZE}"):
        map_seed(split, size, 0)
    for ok in ("train", None):  # the training split and procedural maps still work at this size
        gym.make("MemoryMaze2D-9x9-v0", size=size, split=ok).reset(seed=0)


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
        gym.make("MemoryMaze2D-9x9-v0", size=size, split=None)


def test_the_largest_size_resets():
    env = gym.make("MemoryMaze2D-9x9-v0", size=MAX_SIZE, split=None, burn_in=10)
    obs, _ = env.reset(seed=0)
    assert obs["view"].shape == (3, 3, 3)


@pytest.mark.parametrize("size", [9, 11])
def test_map_version_1_training_maps_are_distinct_layouts_and_keep_the_eval_maps(size):
    v1 = [split_map("train", size, i, 1) for i in range(SPLIT_SIZES["train"])]
    walls = [m.walls.tobytes() for m in v1]
    assert len(set(walls)) == SPLIT_SIZES["train"]  # the paper's "5,000 unique maps", as wall layouts
    v0 = [split_map("train", size, i, 0) for i in range(SPLIT_SIZES["train"])]
    if size == 9:
        assert len({m.walls.tobytes() for m in v0}) == 4488  # why version 1 exists
    # a -v0 map whose layout is new stays: only repeats, and maps whose layout a redraw took first, change
    assert sum(a == b for a, b in zip(v0, v1)) == (4449 if size == 9 else SPLIT_SIZES["train"])
    repeats = [i for i in range(len(v0)) if v0[i].walls.tobytes() in {m.walls.tobytes() for m in v0[:i]}]
    assert all(v1[i] != v0[i] for i in repeats)
    for split in ("validation", "test"):
        for i in range(SPLIT_SIZES[split]):
            assert map_seed(split, size, i, 1).spawn_key == map_seed(split, size, i, 0).spawn_key  # the same eval maps
            assert split_map(split, size, i, 1).walls.tobytes() not in set(walls)


def test_the_v1_ids_use_map_version_1_and_score_the_v0_test_episodes():
    for v1 in ("MemoryMaze2D-9x9-v1", "MemoryMaze2D-9x9-LongHorizon-v1"):
        assert gym.spec(v1).kwargs["map_version"] == 1 and splits.env_map_version(v1) == 1
    assert splits.env_map_version("MemoryMaze2D-9x9-v0") == 0
    v1 = "MemoryMaze2D-9x9-v1"
    redrawn = next(i for i in range(SPLIT_SIZES["train"]) if split_map("train", 9, i, 1) != split_map("train", 9, i, 0))
    with pytest.warns(DeprecationWarning, match="out of date"):
        old = gym.make("MemoryMaze2D-9x9-v0", expose_state=True)
    new = gym.make("MemoryMaze2D-9x9-v1", expose_state=True)
    _, a = old.reset(seed=redrawn)
    _, b = new.reset(seed=redrawn)
    assert np.array_equal(b["state"]["walls"], split_map("train", 9, redrawn, 1).walls)
    assert not np.array_equal(a["state"]["walls"], b["state"]["walls"])
    for seed in (0, 7, 99):  # the test episodes are the same, context and all
        old_test, new_test = (gym.make(i, split="test", expose_state=True) for i in ("MemoryMaze2D-9x9-v0", v1))
        (_, i1), (_, i2) = old_test.reset(seed=seed), new_test.reset(seed=seed)
        assert np.array_equal(i1["state"]["walls"], i2["state"]["walls"])
        assert np.array_equal(i1["state"]["goal"], i2["state"]["goal"])
        assert np.array_equal(i1["context"].actions, i2["context"].actions)


@pytest.mark.parametrize("bad", [2, -1, True, "1", None])
def test_a_bad_map_version_names_the_choices(bad):
    with pytest.raises(InvalidEnvArgument, match=r"map_version=.*not one of \(0, 1\)"):
        gym.make("MemoryMaze2D-9x9-v1", map_version=bad)


@pytest.mark.parametrize("size", [5, 7])
def test_map_version_1_needs_size_9_for_the_training_split_too(size):
    with pytest.raises(InvalidEnvArgument, match=f"map_version 1 has no maps of size={size}.*size >= {MIN_EVAL_SIZE}"):
        gym.make("MemoryMaze2D-9x9-v1", size=size)
    gym.make("MemoryMaze2D-9x9-v1", size=size, split=None).reset(seed=0)  # procedural maps still work
