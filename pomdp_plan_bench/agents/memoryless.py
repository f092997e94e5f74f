"""The memoryless reference agent: plans from the current observation and goal alone.

It ignores the context, so it bounds what a planner gets without memory.

* Mazes: the 3x3 view shows only the neighbouring cells, and the goal view says nothing about
  where the goal is. Open loop, the one move it can make safely is a step onto a floor neighbour
  (a seeded random one); the plan then ends, the episode is truncated and scored by eq. 12.
  Closed loop (``--replan-every 1``) this is a random walk that never hits a wall.
* SMNIST: the mean training superposition, 2 x the mean training digit (the best constant plan
  under MSE), computed from the train split.
* BlindColorMatching: hold the current pose and suction state (it cannot know where to go).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pomdp_plan_bench.agents import maze_map
from pomdp_plan_bench.agents.random_agent import _no_checkpoint
from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.scoring.protocol import Plan, TaskSpec


class MazeMemoryless:
    """One seeded random step onto a floor cell of the current view."""

    def __init__(self, task: TaskSpec) -> None:
        self.rng = np.random.default_rng(0)

    def reset(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def plan(self, context: Context, observation: Any, goal: Any | None) -> Plan:
        options = maze_map.open_directions(np.asarray(observation["view"]))
        # Every floor cell of a generated maze has a floor neighbour; the guard is for hand-made levels.
        action = options[int(self.rng.integers(len(options)))] if options else 0
        return Plan(actions=np.array([action], dtype=np.int64))


class SMNISTMemoryless:
    """The constant plan 2 x mean training digit."""

    def __init__(self, task: TaskSpec) -> None:
        from pomdp_plan_bench.envs.smnist.env import ACTION_SCALE
        from pomdp_plan_bench.envs.smnist.metrics import mean_superposition
        from pomdp_plan_bench.envs.smnist.mnist_source import load_split

        mnist_dir = task.env_kwargs.get("mnist_dir")
        mean = mean_superposition(load_split("train", mnist_dir).images)  # (784,) in [0, 2]
        self.actions = np.clip(mean / ACTION_SCALE, 0.0, 1.0).astype(np.float32).reshape(-1, 1)

    def plan(self, context: Context, observation: Any, goal: Any | None) -> Plan:
        return Plan(actions=self.actions.copy())


class BCMMemoryless:
    """Holds the current pose: the joint targets it observes now and the suction as it is.

    Without memory it knows neither where the cubes nor the tiles are, so the safe plan is to keep
    what the context already achieved (a cube held stays held, placed cubes stay placed).
    """

    def __init__(self, task: TaskSpec) -> None:
        self.task = task

    def plan(self, context: Context, observation: Any, goal: Any | None) -> Plan:
        obs = np.asarray(observation, dtype=np.float32)
        space: Any = self.task.action_space  # BlindColorMatching's Box
        action = np.empty(space.shape, dtype=np.float32)
        from pomdp_plan_bench.envs.bcm.kinematics import JOINT_LIMITS  # lazy: pulls in pybullet's module

        # Actions are joint targets as fractions of the joint limits; both observation layouts
        # start with the joint positions in radians.
        action[:7] = obs[:7] / JOINT_LIMITS
        held = obs[7:10].max() if obs.size == 43 else obs[7]  # mdp: held-cube one-hot; pomdp: holding flag
        action[7] = 1.0 if held > 0.5 else -1.0
        action = np.clip(action, space.low, space.high)
        return Plan(actions=np.repeat(action[None], self.task.horizon, axis=0))


def maze(task: TaskSpec, checkpoint: Path | None, seed: int) -> MazeMemoryless:
    """Factory of the maze memoryless planner (named by the maze task spec); takes no checkpoint."""
    _no_checkpoint("memoryless", checkpoint)
    return MazeMemoryless(task)


def smnist(task: TaskSpec, checkpoint: Path | None, seed: int) -> SMNISTMemoryless:
    """Factory of the SMNIST memoryless planner; takes no checkpoint."""
    _no_checkpoint("memoryless", checkpoint)
    return SMNISTMemoryless(task)


def bcm(task: TaskSpec, checkpoint: Path | None, seed: int) -> BCMMemoryless:
    """Factory of the BlindColorMatching memoryless planner; takes no checkpoint."""
    _no_checkpoint("memoryless", checkpoint)
    return BCMMemoryless(task)
