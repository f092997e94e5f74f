"""The walker reference agent: a wall-avoiding random walk, the closed-loop baseline of the mazes.

It has no memory and ignores the goal. Each call it steps at random (seeded) onto a floor cell
its current view shows, never straight back the way it came unless that is the only floor
neighbour (a dead end). The way it came is the context's last action, so it keeps no state of its
own between calls.

It plans one step: it knows nothing beyond its view. With ``--replan-every 1`` the harness asks
again after every step and the walk runs until the goal or the horizon; open loop (or with
``--replan-every k > 1``) the plan runs out after its one step and the episode is scored there,
as the memoryless agent's is. It is a closed-loop reference: it shows how much of the task a
closed loop solves without memory.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pomdp_plan_bench.agents import maze_map
from pomdp_plan_bench.agents.random_agent import _no_checkpoint
from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.envs.maze.generator import FLOOR_COLOR
from pomdp_plan_bench.errors import AgentError
from pomdp_plan_bench.experts.maze_bfs import ACTION_DELTAS
from pomdp_plan_bench.scoring.protocol import Plan, TaskSpec

# REVERSE[a] is the action that undoes a (up <-> down, left <-> right).
REVERSE: tuple[int, ...] = tuple(ACTION_DELTAS.index((-dr, -dc)) for dr, dc in ACTION_DELTAS)


def came_by(context: Context) -> int | None:
    """The last action of `context` if it moved the agent (its neighbour was floor), else None."""
    if len(context.actions) == 0:
        return None
    action = int(context.actions[-1])
    view = np.asarray(context.observations["view"][-1])  # (v, v, 3): the view that action was taken at
    h = view.shape[0] // 2
    dr, dc = ACTION_DELTAS[action]
    return action if np.array_equal(view[h + dr, h + dc], FLOOR_COLOR) else None


def step_options(view: np.ndarray, last: int | None) -> list[int]:
    """The floor moves of `view`, without the one back along `last` unless it is the only one."""
    options = maze_map.open_directions(view)
    onward = [a for a in options if last is None or a != REVERSE[last]]
    return onward or options


class MazeWalker:
    """One seeded random step onto a floor neighbour, not back the way it came."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int) -> None:
        """Reseed per episode, so that results do not depend on the order episodes run in."""
        self.rng = np.random.default_rng(seed)

    def plan(self, context: Context, observation: Any, goal: Any | None) -> Plan:
        options = step_options(np.asarray(observation["view"]), came_by(context))
        # Every floor cell of a generated maze has a floor neighbour; the guard is for hand-made levels.
        action = options[int(self.rng.integers(len(options)))] if options else 0
        return Plan(actions=np.array([action], dtype=np.int64))


def make(task: TaskSpec, checkpoint: Path | None, seed: int) -> MazeWalker:
    """Factory (see pomdp_plan_bench.scoring.protocol.AgentFactory); takes no checkpoint."""
    _no_checkpoint("walker", checkpoint)
    if task.family != "maze":
        raise AgentError(
            f"agent 'walker' has no planner for {task.env_id} (task family {task.family!r}); it walks the mazes only."
        )
    return MazeWalker(seed)
