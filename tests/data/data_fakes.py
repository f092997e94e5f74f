"""A tiny env and expert following the suite's contract, for testing the data machinery alone.

FakeCorridor: a ring of `n` cells; the observation is the 3-cell colour view around the agent and
the goal cell; actions 0 (left) / 1 (right). Each level (map) is a colouring of the ring drawn
from the level id; a split names a disjoint range of level ids, reset(seed=s) plays level
s % n_maps of the split, as the maze does.
"""

from __future__ import annotations

from typing import ClassVar

import gymnasium as gym
import numpy as np

from pomdp_plan_bench.contract import check_mode
from pomdp_plan_bench.errors import EpisodeFinished, InvalidAction, InvalidEnvArgument

SPLITS = {"train": (0, 10), "validation": (1000, 3), "test": (2000, 3)}  # first level id, number of maps


class FakeCorridorEnv(gym.Env):
    expert_entry_point = "data_fakes:FakeCorridorExpert"
    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(
        self, n: int = 7, split: str = "train", episode_length: int = 50, mode: str = "plan", expose_state: bool = False
    ):
        if split not in SPLITS:
            raise InvalidEnvArgument(f"split={split!r}")
        self.mode = check_mode("FakeCorridorEnv", mode)
        self.n, self.split, self.episode_length, self.expose_state = n, split, episode_length, expose_state
        self.observation_space = gym.spaces.Dict(
            {
                "view": gym.spaces.Box(0, 3, (3, 2), np.uint8),
                "goal": gym.spaces.Box(0, n - 1, (1,), np.int64),
            }
        )
        self.action_space = gym.spaces.Discrete(2)

    def _obs(self):
        idx = (self.pos + np.arange(-1, 2)) % self.n
        return {
            "view": np.stack([self.colors[idx], self.colors[idx] % 2], 1).astype(np.uint8),
            "goal": np.array([self.goal], dtype=np.int64),
        }

    def _info(self):
        if not self.expose_state:
            return {}
        return {
            "state": {"pos": np.int64(self.pos), "goal": np.int64(self.goal), "layout_id": np.int64(self.layout_id)}
        }

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        first, n_maps = SPLITS[self.split]
        self.layout_id = first + (0 if seed is None else seed) % n_maps
        self.colors = np.random.default_rng(self.layout_id).integers(0, 4, self.n)
        self.pos = int(self.np_random.integers(self.n))
        self.goal = int(self.np_random.integers(self.n))
        self.t, self.done = 0, False
        return self._obs(), self._info()

    def step(self, action):
        if self.done:
            raise EpisodeFinished("step after the end")
        if not self.action_space.contains(action):
            raise InvalidAction(f"action={action!r}")
        self.pos = (self.pos + (1 if int(action) == 1 else -1)) % self.n
        reward = 0.0
        if self.pos == self.goal:
            reward = 1.0
            self.goal = int(self.np_random.integers(self.n))
        self.t += 1
        truncated = self.t >= self.episode_length
        self.done = truncated
        return self._obs(), reward, False, truncated, self._info()


class FakeCorridorExpert:
    def reset(self, env, seed=None):
        self.env = env.unwrapped
        self.rng = np.random.default_rng(seed)

    def act(self, observation, info):
        e = self.env
        right = (e.goal - e.pos) % e.n
        if self.rng.random() < 0.2:
            return int(self.rng.integers(2))
        return 1 if right <= e.n // 2 else 0


FAKE_CARD = """\
# A tiny card for the data tests.
dataset_id = "pomdp-plan-bench-test/fakecorridor/expert-{split}-v0"
env_id = "FakeCorridor-v0"
split = "{split}"
num_episodes = {num_episodes}
episode_length = {episode_length}
expert = "default"
seed = {seed}
format_version = 1
env_version = 0
shard_size = {shard_size}
layout_key = "layout_id"
description = "fake corridor, for tests"

[env_kwargs]
split = "{split}"
episode_length = {episode_length}

[eval_env_kwargs]
split = "test"

[canonical]
sha256 = ""
size_bytes = 0
"""
