"""`offline_arrays`: a dataset's steps as the flat arrays d3rlpy / CORL take."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import pomdp_plan_bench.data as D
from pomdp_plan_bench.data.offline import offline_arrays
from pomdp_plan_bench.envs.maze.env import flatten_observation
from pomdp_plan_bench.errors import InvalidDataArgument

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """A 3-episode x 50-step maze dataset, built from a copy of the mini card in a temporary Minari root."""
    tmp = tmp_path_factory.mktemp("offline")
    card = (ROOT / "datasets" / "memorymaze2d-9x9-mini.toml").read_text()
    card = card.split("[canonical]")[0].replace("expert-mini-v2", "expert-tiny-v2")
    card = card.replace("num_episodes = 64", "num_episodes = 3").replace("episode_length = 1000", "episode_length = 50")
    (tmp / "cards").mkdir()
    (tmp / "cards" / "maze-tiny.toml").write_text(card.replace("shard_size = 16", "shard_size = 3"))
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", str(tmp / "minari"))
        mp.setenv("POMDP_BENCH_CARDS", str(tmp / "cards"))
        D.collect(D.find_card("maze-tiny"), progress=False)
        yield D.load("maze-tiny")


def test_arrays_line_up_with_the_episodes(dataset) -> None:
    arrays = offline_arrays(dataset)
    assert arrays.observations.shape == (150, 54) and arrays.observations.dtype == np.float32
    assert arrays.next_observations.shape == (150, 54)
    assert arrays.actions.shape == (150,) and arrays.actions.dtype == np.int64
    assert arrays.keys == ("goal", "view")
    assert arrays.episode_starts.tolist() == [0, 50, 100, 150]
    episode = next(dataset.iterate_episodes([1]))
    flat = flatten_observation(episode.observations)
    raw = np.concatenate([flat["goal"], flat["view"]], axis=1)  # sorted keys: goal, then view
    np.testing.assert_array_equal(arrays.observations[50:100], (raw.astype(np.float32) * np.float32(1 / 255))[:-1])
    np.testing.assert_array_equal(offline_arrays(dataset, layout="flat").observations[50:100], raw[:-1])
    np.testing.assert_array_equal(arrays.next_observations[50:99], arrays.observations[51:100])
    np.testing.assert_array_equal(arrays.actions[50:100], episode.actions)
    np.testing.assert_array_equal(arrays.rewards[50:100], episode.rewards)


def test_every_episode_ends_in_a_timeout_or_terminal(dataset) -> None:
    """What d3rlpy's MDPDataset needs to cut the arrays back into episodes."""
    arrays = offline_arrays(dataset)
    ends = np.flatnonzero(np.maximum(arrays.terminals, arrays.timeouts)) + 1
    assert ends.tolist() == arrays.episode_starts[1:].tolist()
    assert set(arrays.as_dict()) == {"observations", "actions", "rewards", "next_observations", "terminals", "timeouts"}


def test_exclude_and_episodes(dataset) -> None:
    arrays = offline_arrays(dataset, episodes=2, exclude=("goal",))
    assert arrays.observations.shape == (100, 27) and arrays.keys == ("view",)


@pytest.mark.parametrize("bad", [0, 4, 1.5, True])
def test_bad_episode_count_names_the_range(dataset, bad) -> None:
    with pytest.raises(InvalidDataArgument, match=r"episodes=.*\[1, 3\]"):
        offline_arrays(dataset, episodes=bad)


def test_the_layout_is_the_envs_flat_float_with_sorted_keys(dataset) -> None:
    """offline_arrays and obs_format="flat_float" share one scale; the key order is sorted (goal, view)."""
    import gymnasium as gym

    from pomdp_plan_bench.flat_layout import flat_vector

    arrays = offline_arrays(dataset, episodes=1)
    episode = next(dataset.iterate_episodes([0]))
    card = D.find_card("maze-tiny")
    env = gym.make(card.env_id, mode="explore", obs_format="flat_float", **card.env_kwargs)
    obs, _ = env.reset(seed=D.episode_seeds(dataset, [0])[0])
    assert list(obs) == ["view", "goal"]  # the env's dict order, which the layout does not follow
    np.testing.assert_array_equal(arrays.observations[0], np.concatenate([obs["goal"], obs["view"]]))
    np.testing.assert_array_equal(flat_vector(obs, env.observation_space, "flat"), arrays.observations[0])
    image = {k: v[0] for k, v in episode.observations.items()}
    np.testing.assert_array_equal(flat_vector(image, dataset.observation_space), arrays.observations[0])


def test_a_bad_layout_names_the_layouts(dataset) -> None:
    with pytest.raises(InvalidDataArgument, match="flat_float"):
        offline_arrays(dataset, layout="unit")
