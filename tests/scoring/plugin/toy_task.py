"""A third-party task defined outside pomdp_plan_bench: its env, its task spec, one registration call.

ToyCount: the context shows a number n in 1..4; the agent must play action 1 exactly n times, then
0. Reward 1 at the end when the count was right. The plan horizon is 6.
"""

from __future__ import annotations

import gymnasium
import numpy as np

from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.registration import register
from pomdp_plan_bench.scoring import Plan
from pomdp_plan_bench.task import MetricDef, Task

HORIZON = 6


class ToyCountEnv(gymnasium.Env):
    """See the module docstring."""

    def __init__(self, mode: str = "plan", split: str = "train") -> None:
        self.split = split
        self.observation_space = gymnasium.spaces.Box(0.0, 5.0, shape=(1,), dtype=np.float32)
        self.action_space = gymnasium.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._n = int(self.np_random.integers(1, 5))
        self._count, self._t = 0, 0
        ctx = Context(observations=np.full((2, 1), self._n, np.float32), actions=np.zeros(2, np.int64))
        return np.zeros(1, np.float32), {"context": ctx}

    def step(self, action):
        self._t += 1
        self._count += int(action)
        done = self._t >= HORIZON or int(action) == 0
        correct = done and self._count == self._n
        return np.zeros(1, np.float32), float(correct), bool(done), False, {"correct": correct}


class ToyCountTask(Task):
    """Accuracy: the fraction of episodes counted right (from the final info)."""

    name = "toycount"
    title = "Toy counting"
    metrics = (MetricDef("accuracy", "Accuracy", True, 0.0),)
    primary = "accuracy"
    memoryless = "toy_task:memoryless"
    context_oracle = "toy_task:context_oracle"

    def plan_horizon(self, env: gymnasium.Env) -> int:
        return HORIZON

    def episode_metrics(self, trace) -> dict[str, float]:
        return {"accuracy": float(bool(trace.final_info.get("correct", False)))}


class _Count:
    def __init__(self, know: bool) -> None:
        self.know = know

    def plan(self, context, observation, goal):
        n = int(np.asarray(context.observations)[0, 0]) if self.know else 2
        return Plan(actions=np.array([1] * n + [0], dtype=np.int64))


def memoryless(task, checkpoint, seed):
    """Always counts to 2 (right in about a quarter of the episodes)."""
    return _Count(know=False)


def context_oracle(task, checkpoint, seed):
    """Counts to the number the context showed."""
    return _Count(know=True)


register("ToyCount-v0", ToyCountEnv, task=ToyCountTask(), disable_env_checker=True)
