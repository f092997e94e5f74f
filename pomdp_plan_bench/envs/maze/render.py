"""Rendering of MemoryMaze2D: a top-down RGB frame of the whole map, or text.

The frame shows every cell in its color, the goal as a white ring, the agent as a white square
and the agent's view as a white outline. The marks are white because no wall color or the floor
(black) is white.
"""

from __future__ import annotations

import numpy as np

from pomdp_plan_bench.envs.maze.generator import MazeLayout

CELL_PX = 16
MARK = np.array((255, 255, 255), dtype=np.uint8)


def render_rgb(
    layout: MazeLayout, agent: tuple[int, int], goal: tuple[int, int], view_size: int, cell_px: int = CELL_PX
) -> np.ndarray:
    """(size * cell_px, size * cell_px, 3) uint8 top-down frame; `agent` and `goal` are (row, col)."""
    frame = np.repeat(np.repeat(layout.colors, cell_px, axis=0), cell_px, axis=1)
    q = cell_px // 4
    gr, gc = goal[0] * cell_px, goal[1] * cell_px
    frame[gr + q : gr + cell_px - q, gc + q : gc + cell_px - q] = MARK  # goal: a ring (filled, then hollowed)
    frame[gr + q + 2 : gr + cell_px - q - 2, gc + q + 2 : gc + cell_px - q - 2] = layout.colors[goal]
    ar, ac = agent[0] * cell_px, agent[1] * cell_px
    frame[ar + q + 1 : ar + cell_px - q - 1, ac + q + 1 : ac + cell_px - q - 1] = MARK  # agent: a square
    half = view_size // 2
    h = layout.size * cell_px
    top, left = max(0, (agent[0] - half) * cell_px), max(0, (agent[1] - half) * cell_px)
    bottom, right = min(h, (agent[0] + half + 1) * cell_px) - 1, min(h, (agent[1] + half + 1) * cell_px) - 1
    frame[top, left : right + 1] = MARK  # the view: an outline
    frame[bottom, left : right + 1] = MARK
    frame[top : bottom + 1, left] = MARK
    frame[top : bottom + 1, right] = MARK
    return frame


def render_ansi(layout: MazeLayout, agent: tuple[int, int], goal: tuple[int, int]) -> str:
    """The map as text: '#' wall, '.' floor, 'A' agent, 'G' goal; one line per row."""
    rows = [["#" if w else "." for w in row] for row in layout.walls.tolist()]
    rows[goal[0]][goal[1]] = "G"
    rows[agent[0]][agent[1]] = "A"
    return "\n".join("".join(row) for row in rows) + "\n"
