"""The context-oracle reference agent: exact planning from what the burn-in context revealed.

No learning and no privileged state; it shows how far perfect use of the context goes.

* Mazes: rebuild the map from the context views by dead reckoning (``maze_map.reconstruct``), find
  the goal cell by matching the goal view against the seen neighbourhoods, and plan the shortest
  path over cells seen to be floor. Its predicted observations are the views the rebuilt map
  shows along the path. If the goal was never seen, or no known path leads there, it falls back
  to the memoryless plan (one step that cannot hit a wall).
* SMNIST: the context holds every pixel of both digits, so it sums them. At resolution 42 or 56
  the observed digits are the bilinear upscales ``M x M^T`` of the 28x28 ones; ``M`` has full
  column rank, so the least-squares inverse ``pinv(M) u pinv(M)^T`` recovers them. With
  ``pixel_subset=True`` (the ``-Subset`` ids) each digit shows only the rows ``S`` of ``M ⊗ M``
  its subset indices pick, a map of rank below 784 (732 of 784 at 42x42); the oracle takes the
  minimum-norm solution ``pinv(S) u``, which leaves the unseen directions at zero. It identifies
  every pair, but it is not the lowest-MSE read (a prior for the unseen directions, such as the
  train split's mean digit, lowers it), so on those ids its MSE is a reference, not a ceiling.
* BlindColorMatching: ``bcm_context_oracle.BCMContextOracle`` rebuilds the expert's belief and
  script from the context, replays the context in a private PyBullet scene of the sensed layout,
  and lets the rebuilt expert finish there; its actions are the plan.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pomdp_plan_bench.agents import maze_map
from pomdp_plan_bench.agents.memoryless import MazeMemoryless
from pomdp_plan_bench.agents.random_agent import _no_checkpoint
from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.errors import AgentError
from pomdp_plan_bench.scoring.protocol import Plan, TaskSpec


class MazeContextOracle:
    """Shortest path to the goal over the map the context revealed."""

    def __init__(self, task: TaskSpec) -> None:
        self.task = task
        self.fallback = MazeMemoryless(task)

    def reset(self, seed: int) -> None:
        self.fallback.reset(seed)

    def plan(self, context: Context, observation: Any, goal: Any | None) -> Plan:
        view = np.asarray(observation["view"])
        rmap = maze_map.reconstruct(np.asarray(context.observations["view"]), np.asarray(context.actions), view)
        target = maze_map.find_goal(rmap, np.asarray(goal))
        path = maze_map.bfs_path(rmap, rmap.agent, target) if target is not None else None
        if not path:  # goal unseen or unreachable on known floor (empty: already there, cannot be)
            return self.fallback.plan(context, observation, goal)
        path = path[: self.task.horizon]
        cells, cell = [], rmap.agent
        for action in path:
            cells.append(cell)
            dr, dc = maze_map.ACTION_DELTAS[action]
            cell = (cell[0] + dr, cell[1] + dc)
        views = np.stack([rmap.view_at(c) for c in cells])  # (H, 3, 3, 3)
        return Plan(actions=np.asarray(path, dtype=np.int64), observations={"view": views})


class SMNISTContextOracle:
    """Sums the two digits the context showed (undoing the bilinear upscale where there is one)."""

    def __init__(self, task: TaskSpec) -> None:
        self.task = task
        self._subset_readout: np.ndarray | None = None  # (784, subset size), built on the first plan

    def _subset_digits(self, pixels: np.ndarray) -> np.ndarray:
        """(2, 784): the minimum-norm 28x28 digits that show `pixels` at the task's subset indices."""
        from pomdp_plan_bench.envs.smnist.pairs import (
            DEFAULT_SUBSET_SEED,
            INPUT_SIDE,
            PLAN_LENGTH,
            bilinear_matrix,
            subset_indices,
        )

        if self._subset_readout is None:
            kwargs = self.task.env_kwargs
            side = int(kwargs.get("resolution", INPUT_SIDE))
            size = PLAN_LENGTH if kwargs.get("subset_size") is None else int(kwargs["subset_size"])
            seed = DEFAULT_SUBSET_SEED if kwargs.get("subset_seed") is None else int(kwargs["subset_seed"])
            upscale = bilinear_matrix(side, INPUT_SIDE)  # (side, 28)
            self._subset_readout = np.linalg.pinv(np.kron(upscale, upscale)[subset_indices(side, size, seed)])
        size = self._subset_readout.shape[1]  # (784, size)
        if pixels.size != 2 * size:
            raise AgentError(
                f"agent 'context-oracle': the context holds {pixels.size} pixels, but the task's pixel subset is "
                f"{size} of each digit ({2 * size} in all); give the agent the TaskSpec of the env it plans on."
            )
        return pixels.reshape(2, size) @ self._subset_readout.T

    def plan(self, context: Context, observation: Any, goal: Any | None) -> Plan:
        from pomdp_plan_bench.envs.smnist.env import ACTION_SCALE
        from pomdp_plan_bench.envs.smnist.pairs import INPUT_SIDE, bilinear_matrix

        pixels = np.asarray(context.observations["pixel"], dtype=np.float64).reshape(-1)  # (L,)
        if self.task.env_kwargs.get("pixel_subset", False):
            target = self._subset_digits(pixels).sum(axis=0)
        else:
            side = round(float(np.sqrt(pixels.size / 2)))
            if 2 * side * side != pixels.size:
                raise AgentError(
                    f"agent 'context-oracle': an SMNIST context of {pixels.size} pixels is not two full square digits."
                )
            digits = pixels.reshape(2, side, side)
            if side != INPUT_SIDE:
                inverse = np.linalg.pinv(bilinear_matrix(side, INPUT_SIDE))  # (28, side)
                digits = inverse @ digits @ inverse.T
            target = digits.sum(axis=0).reshape(-1)
        target = np.clip(target, 0.0, 2.0)  # (784,) in target units
        return Plan(actions=(target / ACTION_SCALE).astype(np.float32).reshape(-1, 1))


def maze(task: TaskSpec, checkpoint: Path | None, seed: int) -> MazeContextOracle:
    """Factory of the maze context-oracle (named by the maze task spec); takes no checkpoint."""
    _no_checkpoint("context-oracle", checkpoint)
    return MazeContextOracle(task)


def smnist(task: TaskSpec, checkpoint: Path | None, seed: int) -> SMNISTContextOracle:
    """Factory of the SMNIST context-oracle (named by the SMNIST task spec); takes no checkpoint."""
    _no_checkpoint("context-oracle", checkpoint)
    return SMNISTContextOracle(task)


def bcm(task: TaskSpec, checkpoint: Path | None, seed: int) -> Any:
    """Factory of the BlindColorMatching context-oracle; imported here: it loads pybullet."""
    _no_checkpoint("context-oracle", checkpoint)
    from pomdp_plan_bench.agents.bcm_context_oracle import BCMContextOracle

    return BCMContextOracle(task)
