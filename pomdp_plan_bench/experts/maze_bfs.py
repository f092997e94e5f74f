"""The scripted BFS explorer of MemoryMaze2D (paper B.2) and shortest-path helpers for the oracle.

The expert knows the true map. It walks a shortest path (breadth-first search from the target,
ties broken by the action order up, down, left, right) to the env's current goal. In
``mode="explore"`` the env draws a new far goal (L1 > threshold, walkable) each time the agent
reaches one, so the expert's random far targets *are* the env's goals and the collected data is
goal-consistent; the env's plan-mode burn-in runs this same loop. One BFS runs per target, never
per step.

Cells are flat indices ``row * size + col``; ``next_cell[cell][a]`` is the cell action `a` leads to
(the same cell when a wall is in the way).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

# Action order of MemoryMaze2D: 0 up (row - 1), 1 down (row + 1), 2 left (col - 1), 3 right (col + 1).
ACTION_DELTAS: tuple[tuple[int, int], ...] = ((-1, 0), (1, 0), (0, -1), (0, 1))


def bfs_distances(next_cell: Sequence[Sequence[int]], target: int) -> list[int]:
    """Shortest-path distance (in steps) from every cell to `target`; -1 where unreachable.

    Moves are symmetric in a grid maze, so a BFS outward from the target gives every cell's distance to it.
    """
    dist = [-1] * len(next_cell)
    dist[target] = 0
    queue = deque([target])
    while queue:
        cell = queue.popleft()
        d = dist[cell] + 1
        for nxt in next_cell[cell]:
            if dist[nxt] < 0:
                dist[nxt] = d
                queue.append(nxt)
    return dist


def greedy_action(next_cell: Sequence[Sequence[int]], dist: Sequence[int], cell: int) -> int:
    """The first action (in action order) that brings `cell` one step closer under `dist`."""
    want = dist[cell] - 1
    moves = next_cell[cell]
    for action in range(4):
        if dist[moves[action]] == want:
            return action
    raise ValueError(
        f"cell {cell} has no move towards the target (distance {dist[cell]}); "
        "it is the target itself or cannot reach it."
    )


def next_cell_table(walls: np.ndarray) -> list[tuple[int, int, int, int]]:
    """``next_cell[cell][a]`` for a (size, size) bool wall grid (wall cells map to themselves)."""
    size = walls.shape[0]
    table = []
    for r in range(size):
        for c in range(size):
            moves = []
            for dr, dc in ACTION_DELTAS:
                rr, cc = r + dr, c + dc
                ok = not walls[r, c] and 0 <= rr < size and 0 <= cc < size and not walls[rr, cc]
                moves.append(rr * size + cc if ok else r * size + c)
            table.append(tuple(moves))
    return table


def shortest_path_actions(walls: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> list[int]:
    """A shortest action list from `start` (row, col) to `goal` (row, col) in the maze `walls`.

    The oracle planner: plays it in ``mode="plan"`` and it reaches the goal. Raises ValueError when
    either cell is a wall or the goal cannot be reached.
    """
    walls = np.asarray(walls, dtype=bool)
    size = walls.shape[0]
    for name, (r, c) in (("start", start), ("goal", goal)):
        if not (0 <= r < size and 0 <= c < size) or walls[r, c]:
            raise ValueError(f"shortest_path_actions: {name}={(r, c)} is not a floor cell of this {size}x{size} maze.")
    table = next_cell_table(walls)
    return path_actions(table, bfs_distances(table, goal[0] * size + goal[1]), start[0] * size + start[1])


def path_actions(next_cell: Sequence[Sequence[int]], dist: Sequence[int], start: int) -> list[int]:
    """Follow `dist` (from :func:`bfs_distances`) from `start` to its target; the actions taken."""
    if dist[start] < 0:
        raise ValueError(f"cell {start} cannot reach the target.")
    actions, cell = [], start
    while dist[cell] > 0:
        action = greedy_action(next_cell, dist, cell)
        actions.append(action)
        cell = next_cell[cell][action]
    return actions


class MazeBFSExpert:
    """Walks the shortest path to the env's current goal (one BFS per goal).

    Works on ``MemoryMaze2DEnv`` in either mode: in ``explore`` it follows every new goal the env
    draws (the paper's data-collection policy), in ``plan`` it is the oracle and reaches the goal.
    """

    def __init__(self) -> None:
        self._env: Any = None
        self._target: int | None = None
        self._table: Any = None
        self._dist: list[int] = []

    def reset(self, env: gym.Env, seed: int | None = None) -> None:
        """Bind to `env` (right after its reset); the expert is deterministic, `seed` is unused."""
        self._env = env.unwrapped
        self._target = None

    def act(self, observation: Any, info: dict) -> int:
        env = self._env
        if env is None:
            raise RuntimeError("MazeBFSExpert.act called before reset(env).")
        goal, cell, table = env.goal_cell, env.agent_cell, env.next_cell_table
        # A new goal or a new maze (each reset builds a new table object): one BFS.
        if goal != self._target or table is not self._table:
            self._dist = bfs_distances(table, goal)
            self._target, self._table = goal, table
        return greedy_action(table, self._dist, cell)
