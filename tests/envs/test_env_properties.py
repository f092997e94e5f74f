"""Property tests of every env (hypothesis): random kwargs in range and random actions give
observations in the space, and a seeded replay in a new env is identical step for step."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pomdp_plan_bench  # noqa: F401  (registers the ids)
from pomdp_plan_bench.envs.maze.vector_env import MemoryMaze2DVectorEnv

# A few seconds per env on one core; no deadline, since a first reset builds cached tables.
FAST = settings(max_examples=12, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])


def _flat(obs: Any) -> list[np.ndarray]:
    """The arrays of an observation, in a fixed order (Dict spaces by key)."""
    if isinstance(obs, dict):
        return [np.asarray(obs[k]) for k in sorted(obs)]
    return [np.asarray(obs)]


def _rollout(make: Any, seed: int, actions: list[Any]) -> list[tuple]:
    """Reset a new env with `seed`, play `actions` (resetting as episodes end); every step checked in space."""
    env = make()
    obs, _ = env.reset(seed=seed)
    assert obs in env.observation_space, obs
    trace = [(_flat(obs), 0.0, False, False)]
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(a)
        assert obs in env.observation_space, obs
        assert np.isfinite(reward)
        trace.append((_flat(obs), float(reward), bool(terminated), bool(truncated)))
        if terminated or truncated:
            obs, _ = env.reset()
            assert obs in env.observation_space
            trace.append((_flat(obs), 0.0, False, False))
    env.close()
    return trace


def _assert_same(a: list[tuple], b: list[tuple]) -> None:
    assert len(a) == len(b)
    for (obs_a, *rest_a), (obs_b, *rest_b) in zip(a, b):
        assert rest_a == rest_b
        for x, y in zip(obs_a, obs_b):
            np.testing.assert_array_equal(x, y)


odd = st.integers(2, 7).map(lambda k: 2 * k + 1)  # 5 .. 15
maze_kwargs = st.fixed_dictionaries(
    {
        "size": odd,
        "view_size": st.sampled_from([1, 3, 5]),
        "burn_in": st.integers(0, 40),
        "goal_threshold": st.integers(0, 12),
        "horizon": st.integers(1, 40),
        "mode": st.sampled_from(["plan", "explore"]),
        "split": st.sampled_from(["train", None]),
        "episode_length": st.integers(1, 60),
    }
)


@pytest.mark.integration  # over a few seconds: out of the unit tier
@FAST
@given(kwargs=maze_kwargs, seed=st.integers(0, 2**31 - 1), actions=st.lists(st.integers(0, 3), max_size=80))
def test_maze_observations_in_space_and_seeded_replay_identical(kwargs, seed, actions):
    def make():
        return gym.make("MemoryMaze2D-9x9-v2", **kwargs)

    _assert_same(_rollout(make, seed, actions), _rollout(make, seed, actions))


@FAST
@given(
    kwargs=maze_kwargs,
    num_envs=st.integers(1, 4),
    seed=st.integers(0, 2**31 - 1),
    steps=st.lists(st.lists(st.integers(0, 3), min_size=4, max_size=4), max_size=40),
)
@pytest.mark.integration  # over a few seconds: out of the unit tier
def test_maze_vector_env_observations_in_space_and_seeded_replay_identical(kwargs, num_envs, seed, steps):
    actions = [np.array(s[:num_envs], dtype=np.int64) for s in steps]

    def run() -> list[list[np.ndarray]]:
        env = MemoryMaze2DVectorEnv(num_envs=num_envs, **kwargs)
        obs, _ = env.reset(seed=seed)
        out = [_flat(obs)]
        for a in actions:
            obs, reward, terminated, truncated, _ = env.step(a)
            assert obs in env.observation_space
            out.append([*_flat(obs), reward, terminated, truncated])
        return out

    for x, y in zip(run(), run(), strict=True):
        for u, v in zip(x, y, strict=True):
            np.testing.assert_array_equal(u, v)


smnist_kwargs = st.fixed_dictionaries(
    {
        "mode": st.sampled_from(["plan", "explore"]),
        "split": st.sampled_from(["train", "test"]),
        "resolution": st.sampled_from([28, 42, 56]),
        "pixel_subset": st.just(True),
        "subset_size": st.integers(1, 40),  # short episodes: context 2 x subset_size, then 784 plan steps
        "subset_seed": st.integers(0, 1000),
    }
)


@FAST
@given(
    kwargs=smnist_kwargs, seed=st.integers(0, 2**31 - 1), actions=st.lists(st.floats(0.0, 1.0, width=32), max_size=100)
)
def test_smnist_observations_in_space_and_seeded_replay_identical(kwargs, seed, actions):
    steps = [np.array([a], dtype=np.float32) for a in actions]

    def make():
        return gym.make("SMNIST-v0", **kwargs)

    _assert_same(_rollout(make, seed, steps), _rollout(make, seed, steps))


bcm_kwargs = st.fixed_dictionaries(
    {
        "observation": st.sampled_from(["pomdp", "mdp"]),
        "split": st.sampled_from(["train", "test", "all"]),
        "max_episode_steps": st.integers(2, 40),
    }
)


@settings(max_examples=5, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    kwargs=bcm_kwargs,
    seed=st.integers(0, 2**31 - 1),
    actions=st.lists(st.lists(st.floats(-1.0, 1.0, width=32), min_size=8, max_size=8), max_size=40),
)
def test_bcm_observations_in_space_and_seeded_replay_identical(kwargs, seed, actions):
    # Explore mode only: a plan-mode reset runs the expert's whole episode (seconds), tested elsewhere.
    steps = [np.array(a, dtype=np.float32) for a in actions]

    def make():
        return gym.make("BlindColorMatching-v0", mode="explore", horizon=1, **kwargs)

    _assert_same(_rollout(make, seed, steps), _rollout(make, seed, steps))
