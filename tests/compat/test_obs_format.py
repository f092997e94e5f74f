"""The maze's `obs_format` option: flat views equal the image views reshaped, in the single and vector env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import pomdp_plan_bench
from pomdp_plan_bench.envs.maze.env import flatten_observation, format_observation
from pomdp_plan_bench.errors import InvalidEnvArgument

ID = "MemoryMaze2D-9x9-v2"


def _rollout(env: gym.Env, seed: int, steps: int) -> tuple[list, dict]:
    obs, info = env.reset(seed=seed)
    seen = [obs]
    for t in range(steps):
        obs, _, terminated, truncated, _ = env.step(t % 4)
        seen.append(obs)
        if terminated or truncated:  # a plan-mode episode ends at the first wall
            break
    return seen, info


@pytest.mark.parametrize("mode", ["plan", "explore"])
@pytest.mark.parametrize("obs_format", ["flat", "flat_float"])
def test_flat_formats_are_the_image_views_reshaped(mode: str, obs_format: str) -> None:
    image, image_info = _rollout(gym.make(ID, mode=mode), seed=3, steps=5)
    env = gym.make(ID, mode=mode, obs_format=obs_format)
    flat, flat_info = _rollout(env, seed=3, steps=5)
    for a, b in zip(image, flat):
        assert env.observation_space.contains(b)
        expected = flatten_observation(a)
        scale = 255.0 if obs_format == "flat_float" else 1.0
        for key in ("view", "goal"):
            assert b[key].shape == (27,)
            np.testing.assert_allclose(b[key] * scale, expected[key], rtol=1e-6)
    if mode == "plan":
        assert flat_info["context"].observations["view"].shape == (100, 27)
        assert flat_info["context"] == image_info["context"].__class__(
            observations=format_observation(image_info["context"].observations, obs_format),
            actions=image_info["context"].actions,
        )


def test_default_format_is_unchanged_image_views() -> None:
    env = gym.make(ID)
    obs, _ = env.reset(seed=0)
    assert obs["view"].shape == (3, 3, 3) and obs["view"].dtype == np.uint8


def test_vector_env_flat_equals_single_env() -> None:
    vec = gym.make_vec(ID, 2, vectorization_mode="vector_entry_point", mode="explore", obs_format="flat_float")
    sync = gym.make_vec(ID, 2, vectorization_mode="sync", mode="explore", obs_format="flat_float")
    a, _ = vec.reset(seed=5)
    b, _ = sync.reset(seed=5)
    for _ in range(4):
        assert vec.observation_space.contains(a)
        np.testing.assert_array_equal(a["view"], b["view"])
        np.testing.assert_array_equal(a["goal"], b["goal"])
        a, *_ = vec.step(np.array([1, 3]))
        b, *_ = sync.step(np.array([1, 3]))


@pytest.mark.parametrize("bad", ["vector", "FLAT", 3, None])
def test_unknown_obs_format_names_the_choices(bad) -> None:
    with pytest.raises(InvalidEnvArgument, match="obs_format=.*flat_float"):
        gym.make(ID, obs_format=bad)


def test_flatten_wrapper_is_public_at_the_top_level() -> None:
    env = pomdp_plan_bench.FlattenMazeObservation(gym.make(ID))
    obs, _ = env.reset(seed=0)
    assert obs["view"].shape == (27,) and env.observation_space.contains(obs)


def test_keys_to_action_cover_every_action() -> None:
    keys = gym.make(ID).unwrapped.get_keys_to_action()
    assert sorted(keys.values()) == [0, 1, 2, 3]
    assert all(isinstance(k, tuple) and len(k) == 1 for k in keys)
