"""A tiny fake env for the scoring tests, registered with gymnasium, and helpers to write agent modules.

CorridorEnv: the agent stands at cell 0 of a corridor of 8 cells and must walk to a hidden target
cell. The context (3 steps) shows a beacon equal to the target; after it the beacon reads 0.
Actions: 0 stay, 1 forward, 2 back. Reward 1 and termination on the target; truncation after
`horizon` = 6 plan steps. `info["state"]` (expose_state=True) holds the target.
"""

from __future__ import annotations

import sys
import textwrap

import gymnasium
import numpy as np
import pytest

from pomdp_plan_bench.contract import Context, check_mode
from pomdp_plan_bench.errors import EpisodeFinished
from pomdp_plan_bench.registration import register
from pomdp_plan_bench.scoring.tasks import Task

FAKE_ID = "ScoringFakeCorridor-v0"
LENGTH = 8
CONTEXT = 3


class CorridorEnv(gymnasium.Env):
    """See the module docstring."""

    def __init__(self, mode: str = "plan", split: str = "train", expose_state: bool = False) -> None:
        self.mode = check_mode("CorridorEnv", mode)
        self.split = split
        self.expose_state = expose_state
        self.horizon = 6
        self.observation_space = gymnasium.spaces.Box(0.0, float(LENGTH), shape=(2,), dtype=np.float32)
        self.action_space = gymnasium.spaces.Discrete(3)
        self._buffer = np.zeros(2, dtype=np.float32)  # reused on purpose: the harness must copy
        self._done = True

    def _obs(self, beacon: float) -> np.ndarray:
        self._buffer[:] = (self._pos, beacon)
        return self._buffer

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        # The test split uses other targets than train, as a real env's maps would.
        self._target = int(self.np_random.integers(2, 7)) if self.split == "test" else 1
        self._pos, self._t, self._done = 0, 0, False
        info = {"distance": self._target}
        if self.mode == "plan":
            obs = np.array([[0.0, self._target]] * CONTEXT, dtype=np.float32)
            info["context"] = Context(observations=obs, actions=np.zeros(CONTEXT, dtype=np.int64))
        if self.expose_state:
            info["state"] = {"target": np.int64(self._target)}
        return self._obs(0.0), info

    def step(self, action):
        if self._done:
            raise EpisodeFinished("CorridorEnv: step after the end; call reset().")
        self._pos = int(np.clip(self._pos + {0: 0, 1: 1, 2: -1}[int(action)], 0, LENGTH - 1))
        self._t += 1
        terminated = self._pos == self._target
        truncated = not terminated and self._t >= self.horizon
        self._done = terminated or truncated
        info = {"distance": abs(self._target - self._pos)}
        if self.expose_state:
            info["state"] = {"target": np.int64(self._target)}
        return self._obs(0.0), float(terminated), terminated, truncated, info


class CorridorTask(Task):
    name = "corridor"

    def plan_horizon(self, env: gymnasium.Env) -> int:
        return env.unwrapped.horizon


# disable_env_checker: it reuses its observation buffer on purpose
register(FAKE_ID, CorridorEnv, task=CorridorTask(), disable_env_checker=True)


@pytest.fixture
def fake_id() -> str:
    return FAKE_ID


@pytest.fixture
def agent_module(tmp_path, monkeypatch):
    """Write a module of agents to tmp_path and make it importable; returns a function(name, source)."""
    monkeypatch.syspath_prepend(str(tmp_path))
    written = []

    def write(name: str, source: str) -> str:
        (tmp_path / f"{name}.py").write_text(textwrap.dedent(source))
        written.append(name)
        return name

    yield write
    for name in written:
        sys.modules.pop(name, None)


@pytest.fixture
def no_cards(tmp_path, monkeypatch):
    """An empty dataset-cards folder, so the split check sees no cards."""
    folder = tmp_path / "no_cards"
    folder.mkdir()
    monkeypatch.setenv("POMDP_BENCH_CARDS", str(folder))
    return folder
