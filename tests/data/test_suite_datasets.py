"""The shipped cards against the suite's real envs: the mini cards rebuild to their canonical bytes."""

import numpy as np
import pytest

import pomdp_plan_bench.data as D
from pomdp_plan_bench.errors import DataSourceError


@pytest.fixture
def real_cards(minari_root, monkeypatch):
    monkeypatch.delenv("POMDP_BENCH_CARDS", raising=False)


def _build_matches_card(name, workers=1):
    card = D.find_card(name)
    assert card.sha256, f"{name} has no canonical checksum; run pomdp-bench collect {name} --update-card"
    result = D.collect(card, workers=workers, progress=False)
    assert result.matches_card, (
        f"{name} rebuilt to {result.sha256} / {result.size_bytes} B, card says "
        f"{card.sha256} / {card.size_bytes} B: the env changed; bump its version or refresh the card"
    )
    report = D.verify(card)
    assert report.ok, [c for c in report.checks if not c.ok]
    return card


def test_maze_mini_rebuilds_to_canonical_bytes_and_samples(real_cards):
    _build_matches_card("memorymaze2d-9x9-mini-test")
    card = _build_matches_card("memorymaze2d-9x9-mini", workers=2)
    ds = D.load("memorymaze2d-9x9-mini")  # built already: loads, does not rebuild
    assert ds.total_episodes == 64 and ds.total_steps == 64 * 1000
    episode = ds[0]
    state = episode.infos["state"]
    assert set(state) == {"agent", "goal", "walls", "colors", "map_index"} and len(state["agent"]) == 1001
    assert ds.recover_environment(eval_env=True).spec.kwargs["split"] == "test"
    arrays = D.load_arrays(ds)
    assert arrays.obs.shape == (64 * 1001, 54) and arrays.obs.dtype == np.uint8  # goal (27) then view (27)
    batch = D.WindowSampler(arrays, context_length=100, plan_horizon=64, seed=0).sample(32)
    assert batch.context_obs.shape == (32, 100, 54) and batch.goal.shape == (32, 27)
    dataset_goal = D.WindowSampler(arrays, 100, 64, seed=0, goal="dataset").sample(32).goal
    assert dataset_goal.shape == (32, 27) and dataset_goal.max() <= 255
    stats = D.load_stats(card.name)
    assert stats.obs_mean.shape == (54,) and stats.action_frequency.shape == (4,)
    assert D.episode_seeds(ds, [0, 63]) == [card.episode_seed(0), card.episode_seed(63)]
    # What `minari show` prints above its Download row, which cannot work for a dataset built locally.
    assert "`pomdp-bench collect memorymaze2d-9x9-mini` builds it" in ds.storage.metadata["description"]


def test_maze_mini_rebuilds_to_canonical_bytes_on_the_distinct_training_maps(real_cards):
    from pomdp_plan_bench.envs.maze.splits import split_map

    card = _build_matches_card("memorymaze2d-9x9-mini")
    ds = D.load(card.name)
    assert ds.recover_environment().spec.id == "MemoryMaze2D-9x9-v2"
    for i in (0, 63):
        state = ds[i].infos["state"]
        assert np.array_equal(state["walls"][0], split_map("train", 9, int(state["map_index"][0])).walls)


def test_smnist_mini_rebuilds_to_canonical_bytes(real_cards):
    card = _build_matches_card("smnist-1.5k-mini-test")
    ds = D.load(card.name)
    assert set(ds[0].infos["state"]) == {"indices", "labels"}
    assert ds[0].observations["pixel"].shape == (2353, 1)


@pytest.mark.slow
def test_bcm_mini_rebuilds_to_canonical_bytes(real_cards):
    _build_matches_card("blindcolormatching-mini-test")


def test_load_builds_only_mini_cards(real_cards):
    with pytest.raises(DataSourceError, match="pomdp-bench collect memorymaze2d-9x9-test"):
        D.load("memorymaze2d-9x9-test")
    with pytest.raises(DataSourceError, match="not built"):
        D.load("memorymaze2d-9x9-mini-test", build_mini=False)
    assert D.load("memorymaze2d-9x9-mini-test").total_episodes == 16
