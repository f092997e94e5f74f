"""The random reference agent: uniformly random actions for the whole horizon."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.errors import AgentError
from pomdp_plan_bench.scoring.protocol import Plan, TaskSpec


class RandomAgent:
    """Plans `horizon` actions drawn uniformly from the action space (Discrete or Box)."""

    def __init__(self, task: TaskSpec, seed: int) -> None:
        space = task.action_space
        if not isinstance(space, (gymnasium.spaces.Discrete, gymnasium.spaces.Box)):
            raise AgentError(
                f"agent 'random': {task.env_id} has a {type(space).__name__} action space; only Discrete and Box are supported."
            )
        self.space = space
        self.horizon = task.horizon
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int) -> None:
        """Reseed per episode, so that results do not depend on the order episodes run in."""
        self.rng = np.random.default_rng(seed)

    def plan(self, context: Context, observation: Any, goal: Any | None) -> Plan:
        space = self.space
        if isinstance(space, gymnasium.spaces.Discrete):
            actions = self.rng.integers(space.start, space.start + space.n, size=self.horizon, dtype=np.int64)
        else:
            actions = self.rng.uniform(space.low, space.high, size=(self.horizon, *space.shape)).astype(space.dtype)
        return Plan(actions=actions)


def make(task: TaskSpec, checkpoint: Path | None, seed: int) -> RandomAgent:
    """Factory (see pomdp_plan_bench.scoring.protocol.AgentFactory); takes no checkpoint."""
    _no_checkpoint("random", checkpoint)
    return RandomAgent(task, seed)


def _no_checkpoint(name: str, checkpoint: Path | None) -> None:
    if checkpoint is not None:
        raise AgentError(
            f"agent {name!r} is a reference agent and loads no checkpoint; drop --checkpoint {checkpoint}."
        )
