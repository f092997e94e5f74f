"""The task spec of MemoryMaze2D (appendix B.2): how `pomdp-bench score` scores a maze episode."""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import gymnasium
import numpy as np

from pomdp_plan_bench.envs.maze.core import partial_reward
from pomdp_plan_bench.task import EpisodeTrace, MetricDef, Task

# The per-step error of a planned step the plan did not predict: the largest MSE of [0, 1] views.
MISSING_STEP_MSE = 1.0


class MazeTask(Task):
    """Return (1 at the goal, else eq. 12), Distance, Maze MSE, Success.

    Return is the env's reward sum when the env ended the episode (goal: 1; wall hit or horizon:
    eq. 12). When the plan ends first, the harness truncates the episode and scores eq. 12 at the
    final distance itself, r = (2 size - d) / (2 size). As d = 0 at the goal, every episode's
    Return is 1 - Distance / (2 size). Success is 1 where the episode ended on the goal.

    Maze MSE is the mean, over the H planned steps of the horizon, of the per-step MSE between the
    predicted "view" (scaled to [0, 1] by / 255) and the view the env showed at that step. Steps
    after the env ended the episode (goal, wall) are not counted; a step of the horizon the plan did
    not predict (the plan ran out, or predicted fewer views than it played) counts as the worst
    error 1.0, so a short plan cannot buy a low Maze MSE. It is defined for episodes whose plans
    predict observations.
    """

    name = "maze"
    title = "2D Memory Maze"
    # The paper's Table 1 "Return" is a success rate (docs/results.md), so the normalized score is on Success.
    primary = "success"
    context_oracle = "pomdp_plan_bench.agents.context_oracle:maze"
    memoryless = "pomdp_plan_bench.agents.memoryless:maze"
    walker = "pomdp_plan_bench.agents.walker:make"

    def __init__(self, size: int = 9) -> None:
        self.size = int(size)
        # The farthest a cell can be in L1 is 2 (size - 1) < 2 size; eq. 12 then gives > 0, so the
        # worst distance 2 size matches the worst return 0.
        self.metrics = (
            MetricDef("maze_mse", "Maze MSE", False, MISSING_STEP_MSE, optional=True),
            MetricDef("distance", "Distance", False, float(2 * self.size)),
            MetricDef("return", "Return", True, 0.0),
            # Return is affine in Distance; the paper's Table 1 "Return" fits a success rate instead.
            MetricDef("success", "Success", True, 0.0),
        )

    def plan_horizon(self, env: gymnasium.Env) -> int:
        maze: Any = env.unwrapped  # a MemoryMaze2DEnv
        return int(maze.params.horizon)

    def episode_metrics(self, trace: EpisodeTrace) -> dict[str, float]:
        distance = float(_info_distance(trace.final_info))
        if trace.plan_exhausted:
            ret = partial_reward(distance, self.size)  # the env did not end it
        else:
            ret = float(np.sum(trace.rewards))
        # Stepping onto the goal ends the episode, so distance 0 at the end is reaching the goal.
        out = {"distance": distance, "return": float(ret), "success": float(distance == 0.0)}
        mse = maze_mse(trace)
        if mse is not None:
            out["maze_mse"] = mse
        return out

    def public_test_episodes(self, env_kwargs: dict) -> int | None:
        from pomdp_plan_bench.envs.maze.splits import split_size

        return split_size("test")

    def secret_env_kwargs(self, env_kwargs: dict) -> dict:
        # Procedural mazes from the (secret) reset seed instead of the 100 public test maps.
        return {**env_kwargs, "split": None}

    def held_out(self, env: gymnasium.Env, seed: int) -> bool:
        maze: Any = env.unwrapped
        walls = maze.layout.walls.tobytes()
        return walls not in _seen_walls(self.size)


@lru_cache(maxsize=4)
def _seen_walls(size: int) -> frozenset[bytes]:
    """Wall layouts of every train and validation map (and the public test maps) of `size`."""
    from pomdp_plan_bench.envs.maze.splits import SPLIT_SIZES, split_map

    return frozenset(
        split_map(split, size, i).walls.tobytes()
        for split in ("train", "validation", "test")
        for i in range(SPLIT_SIZES[split])
    )


def _info_distance(info: dict) -> float:
    if "distance" not in info:
        raise KeyError(f"the maze's info has no 'distance' (the final L1 distance to the goal); keys: {sorted(info)}")
    return float(info["distance"])


def maze_mse(trace: EpisodeTrace) -> float | None:
    """Mean per-step view MSE over the planned steps (see MazeTask); None if no plan predicts views."""
    played = len(trace.actions)
    ended_by_env = trace.terminated or trace.truncated
    counted = played if ended_by_env else max(played, trace.horizon)  # the steps the horizon asked for
    errors = np.full(counted, MISSING_STEP_MSE)
    predicted_any = False
    starts = [start for start, _ in trace.plans] + [played]
    for (start, plan), end in zip(trace.plans, starts[1:]):
        predicted = plan.observations
        if isinstance(predicted, dict):
            predicted = predicted.get("view")
        if predicted is None:
            continue
        predicted_any = True
        predicted = np.asarray(predicted, dtype=np.float64) / 255.0  # (H, 3, 3, 3)
        # The steps this plan played: start .. end - 1 (a closed-loop re-plan cuts it at `end`).
        for k in range(min(len(predicted), end - start)):
            actual = np.asarray(trace.observations[start + k]["view"], dtype=np.float64) / 255.0
            errors[start + k] = np.mean((predicted[k] - actual) ** 2)
    if not predicted_any or counted == 0:
        return None
    return float(np.mean(errors))


def make_task(env_kwargs: dict) -> MazeTask:
    """The task of a maze id (its size sets the worst distance): primary metric Success."""
    return MazeTask(env_kwargs.get("size", 9))
