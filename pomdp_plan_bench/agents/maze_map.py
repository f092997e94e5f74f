"""Map reconstruction from MemoryMaze2D views, for the context-oracle (no privileged state).

A view is the (3, 3, 3) RGB of the 3x3 cells around the agent; floor cells are black
(``FLOOR_COLOR``), walls colored. The agent's own position is never observed, so the map is built
in coordinates relative to the first context cell by dead reckoning: an action moves the agent
exactly when the neighbouring cell in its direction is floor in the current view (a move into a
wall leaves it in place). Every view then paints its 3x3 cells into the relative map.

The goal cell is found by matching the goal view (the view centred on the goal) against the
3x3 neighbourhood of every known floor cell of the map.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from pomdp_plan_bench.envs.maze.generator import FLOOR_COLOR
from pomdp_plan_bench.experts.maze_bfs import ACTION_DELTAS

Cell = tuple[int, int]  # (row, col) relative to the first context cell
_FLOOR = np.asarray(FLOOR_COLOR, dtype=np.uint8)


@dataclass
class RelativeMap:
    """Cells seen so far: relative (row, col) -> RGB, and where the agent is now."""

    colors: dict[Cell, tuple[int, int, int]]
    agent: Cell
    half: int  # view radius (1 for 3x3 views)

    def is_floor(self, cell: Cell) -> bool:
        color = self.colors.get(cell)
        return color is not None and color == tuple(_FLOOR.tolist())

    def neighbourhood(self, cell: Cell) -> list[tuple[int, int, tuple[int, int, int] | None]]:
        """(di, dj, color or None if unseen) for the view window around `cell`."""
        h = self.half
        return [
            (di, dj, self.colors.get((cell[0] + di, cell[1] + dj)))
            for di in range(-h, h + 1)
            for dj in range(-h, h + 1)
        ]

    def view_at(self, cell: Cell) -> np.ndarray:
        """(v, v, 3) uint8 the view the map predicts at `cell` (unseen cells drawn as floor)."""
        v = 2 * self.half + 1
        out = np.empty((v, v, 3), dtype=np.uint8)
        out[...] = _FLOOR
        for di, dj, color in self.neighbourhood(cell):
            if color is not None:
                out[di + self.half, dj + self.half] = color
        return out


def paint(colors: dict[Cell, tuple[int, int, int]], view: np.ndarray, at: Cell) -> None:
    """Write the cells of `view` (centred on `at`) into `colors`."""
    h = view.shape[0] // 2
    for i in range(view.shape[0]):
        for j in range(view.shape[1]):
            r, g, b = (int(x) for x in view[i, j])
            colors[(at[0] + i - h, at[1] + j - h)] = (r, g, b)


def reconstruct(views: np.ndarray, actions: np.ndarray, current_view: np.ndarray) -> RelativeMap:
    """The relative map seen by `views` (L, v, v, 3) with `actions` (L,), then `current_view`.

    views[t] is seen at the agent's cell before actions[t]; current_view after the last action.
    """
    h = current_view.shape[0] // 2
    colors: dict[Cell, tuple[int, int, int]] = {}
    pos: Cell = (0, 0)
    for view, action in zip(views, actions):
        paint(colors, view, pos)
        dr, dc = ACTION_DELTAS[int(action)]
        if np.array_equal(view[h + dr, h + dc], _FLOOR):  # blocked moves leave the agent in place
            pos = (pos[0] + dr, pos[1] + dc)
    paint(colors, current_view, pos)
    return RelativeMap(colors=colors, agent=pos, half=h)


def find_goal(rmap: RelativeMap, goal_view: np.ndarray) -> Cell | None:
    """The known floor cell whose neighbourhood best matches `goal_view`, or None.

    A candidate may not contradict the goal view anywhere; among those the one with the most
    seen cells wins (ties: the one nearest the agent in BFS order, so the choice is deterministic).
    """
    h = rmap.half
    best, best_known = None, -1
    for cell in sorted(c for c in rmap.colors if rmap.is_floor(c)):
        known = 0
        for di, dj, color in rmap.neighbourhood(cell):
            if color is None:
                continue
            if color != tuple(int(x) for x in goal_view[di + h, dj + h]):
                break
            known += 1
        else:
            if known > best_known:
                best, best_known = cell, known
    return best


def bfs_path(rmap: RelativeMap, start: Cell, goal: Cell) -> list[int] | None:
    """Shortest action list from `start` to `goal` over known floor cells, or None."""
    if start == goal:
        return []
    parent: dict[Cell, tuple[Cell, int]] = {}
    queue = deque([start])
    seen = {start}
    while queue:
        cell = queue.popleft()
        for action, (dr, dc) in enumerate(ACTION_DELTAS):
            nxt = (cell[0] + dr, cell[1] + dc)
            if nxt in seen or not rmap.is_floor(nxt):
                continue
            seen.add(nxt)
            parent[nxt] = (cell, action)
            if nxt == goal:
                path = []
                while nxt != start:
                    nxt, a = parent[nxt]
                    path.append(a)
                return path[::-1]
            queue.append(nxt)
    return None


def open_directions(view: np.ndarray) -> list[int]:
    """The actions whose neighbouring cell in `view` is floor (moves that cannot hit a wall)."""
    h = view.shape[0] // 2
    return [a for a, (dr, dc) in enumerate(ACTION_DELTAS) if np.array_equal(view[h + dr, h + dc], _FLOOR)]
