"""The SMNIST expert: zeros during the context, the true superposition y during the plan (as the action y / 2)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from pomdp_plan_bench.envs.smnist.env import ACTION_SCALE


class SMNISTExpert:
    """Reads the target y from the env it is bound to (privileged) and emits it pixel by pixel."""

    def __init__(self) -> None:
        self._env: Any = None  # the SMNISTEnv bound at reset

    def reset(self, env: gym.Env, seed: int | None = None) -> None:
        """Bind to `env` (right after its reset); the expert itself is deterministic, so `seed` is unused."""
        self._env = env.unwrapped

    def act(self, observation: Any, info: dict) -> np.ndarray:
        """(1,) float32: 0 in the context phase, y[step - L] / ACTION_SCALE in the plan phase."""
        if self._env is None:
            raise RuntimeError("SMNISTExpert.act before reset(env); bind the expert to an env first.")
        if int(observation["phase"]) == 0:
            return np.zeros(1, dtype=np.float32)
        k = int(observation["step"]) - self._env.context_length
        return (self._env.target[k : k + 1] / np.float32(ACTION_SCALE)).astype(np.float32)
