"""`ContextStream`: the burn-in streamed as the first observations, then the plan-mode episode."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import pomdp_plan_bench
from pomdp_plan_bench.errors import InvalidEnvArgument

MAZE = "MemoryMaze2D-9x9-v2"


def test_context_then_the_plan_episode() -> None:
    plain = gym.make(MAZE, obs_format="flat")
    obs0, info = plain.reset(seed=4)
    context = info["context"]
    env = pomdp_plan_bench.ContextStream(gym.make(MAZE, obs_format="flat"))
    obs, info = env.reset(seed=4)
    seen = [obs["view"]]
    assert info["context_step"]
    for _ in range(len(context)):
        obs, reward, terminated, truncated, info = env.step(0)  # ignored: the expert acted then
        assert reward == 0.0 and not (terminated or truncated)
        seen.append(obs["view"])
    np.testing.assert_array_equal(np.stack(seen[:-1]), context.observations["view"])
    np.testing.assert_array_equal(seen[-1], obs0["view"])
    assert not info["context_step"]
    # From here the env's own plan-mode episode, as without the wrapper.
    a = env.step(3)
    b = plain.step(3)
    np.testing.assert_array_equal(a[0]["view"], b[0]["view"])
    assert a[1:4] == b[1:4]


def test_explore_mode_has_no_context_to_stream() -> None:
    with pytest.raises(InvalidEnvArgument, match="mode='plan'"):
        pomdp_plan_bench.ContextStream(gym.make(MAZE, mode="explore"))


def test_sb3_trains_on_the_streamed_task() -> None:
    sb3 = pytest.importorskip("stable_baselines3")
    env = pomdp_plan_bench.ContextStream(gym.make(MAZE, obs_format="flat_float"))
    model = sb3.PPO("MultiInputPolicy", env, n_steps=256, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    assert model.num_timesteps >= 256
