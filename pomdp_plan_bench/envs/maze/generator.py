"""Procedural maze generation: a pure function of a seeded `np.random.Generator` and a size.

A maze of odd ``size`` n (outer walls included, as in Memory Maze's 9x9 and 15x15) is a grid of
``((n - 1) // 2) ** 2`` rooms at odd (row, col) coordinates, joined through the cells between them.
A randomized depth-first search carves a perfect maze (one route between any two cells, long
winding corridors), then a quarter of the walls still standing between two rooms are knocked out,
so there are loops and more than one route: a planner cannot just follow the only corridor.
Every floor cell is reachable. Walls take random colors from :data:`WALL_PALETTE`, one per wall cell,
so that the 3x3 views are distinctive; the floor color is fixed (:data:`FLOOR_COLOR`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pomdp_plan_bench.errors import InvalidEnvArgument

FLOOR_COLOR: tuple[int, int, int] = (0, 0, 0)
# Eight saturated, well separated colors; none is the floor's black or the renderer's marks.
WALL_PALETTE: np.ndarray = np.array(
    [
        (230, 25, 75),  # red
        (60, 180, 75),  # green
        (0, 130, 200),  # blue
        (255, 225, 25),  # yellow
        (245, 130, 48),  # orange
        (145, 30, 180),  # purple
        (70, 240, 240),  # cyan
        (240, 50, 230),  # magenta
    ],
    dtype=np.uint8,
)
MIN_SIZE = 5
# Largest size: the per-maze tables grow as size**4 (an L1 matrix and goal candidates over cell pairs),
# about 100 MB and seconds per reset at 31x31, 400 MB and half a minute at 51x51.
MAX_SIZE = 31
# Fraction of the walls left between two rooms after carving that are knocked out to make loops.
LOOP_FRACTION = 0.25


@dataclass(frozen=True, eq=False)
class MazeLayout:
    """One generated maze.

    walls: (size, size) bool, True where a cell is a wall (the outer ring is always wall).
    colors: (size, size, 3) uint8 RGB of every cell; floor cells are FLOOR_COLOR.
    Both arrays are read-only, so a layout can be cached and shared.
    """

    walls: np.ndarray
    colors: np.ndarray

    @property
    def size(self) -> int:
        return int(self.walls.shape[0])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MazeLayout):
            return NotImplemented
        return bool(np.array_equal(self.walls, other.walls) and np.array_equal(self.colors, other.colors))

    def __hash__(self) -> int:
        return hash((self.walls.tobytes(), self.colors.tobytes()))


def check_size(size: object, env_name: str = "MemoryMaze2D") -> int:
    """Return `size` if it is an odd int in [MIN_SIZE, MAX_SIZE], else raise InvalidEnvArgument."""
    if (
        isinstance(size, bool)
        or not isinstance(size, (int, np.integer))
        or not MIN_SIZE <= size <= MAX_SIZE
        or size % 2 == 0
    ):
        raise InvalidEnvArgument(
            f"{env_name}: size={size!r} is not a valid maze size; expected an odd int in [{MIN_SIZE}, {MAX_SIZE}] "
            f"(the outer walls are included, e.g. 9 or 15)."
        )
    return int(size)


def generate_maze(rng: np.random.Generator, size: int) -> MazeLayout:
    """Generate a maze of odd `size` from `rng` (same generator state, same maze, bit for bit)."""
    size = check_size(size)
    rooms = (size - 1) // 2
    walls = np.ones((size, size), dtype=bool)
    walls[1::2, 1::2] = False  # every room is floor

    # Randomized depth-first search over the rooms (iterative: no recursion limit on big mazes).
    visited = np.zeros((rooms, rooms), dtype=bool)
    start = (int(rng.integers(rooms)), int(rng.integers(rooms)))
    visited[start] = True
    stack = [start]
    while stack:
        i, j = stack[-1]
        options = [
            (i + di, j + dj)
            for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1))
            if 0 <= i + di < rooms and 0 <= j + dj < rooms and not visited[i + di, j + dj]
        ]
        if not options:
            stack.pop()
            continue
        ni, nj = options[int(rng.integers(len(options)))]
        walls[i + ni + 1, j + nj + 1] = False  # the cell between room (i, j) and room (ni, nj)
        visited[ni, nj] = True
        stack.append((ni, nj))

    # Knock out some of the remaining walls between two rooms: loops, so more than one route.
    between = np.zeros((size, size), dtype=bool)
    between[1:-1:2, 2:-1:2] = True  # between horizontally adjacent rooms
    between[2:-1:2, 1:-1:2] = True  # between vertically adjacent rooms
    standing = np.flatnonzero((between & walls).ravel())
    n_open = min(len(standing), max(1, round(LOOP_FRACTION * len(standing))))
    walls.ravel()[rng.choice(standing, size=n_open, replace=False)] = False

    colors = np.empty((size, size, 3), dtype=np.uint8)
    colors[...] = FLOOR_COLOR
    colors[walls] = WALL_PALETTE[rng.integers(len(WALL_PALETTE), size=int(walls.sum()))]
    walls.flags.writeable = False
    colors.flags.writeable = False
    return MazeLayout(walls=walls, colors=colors)


def layout_from_ascii(rows: list[str], colors: np.ndarray | None = None) -> MazeLayout:
    """A layout from strings of '#' (wall) and '.' (floor), for tests and hand-made levels.

    Walls get palette colors in reading order unless `colors` (size, size, 3) uint8 is given.
    """
    walls = np.array([[ch == "#" for ch in row] for row in rows], dtype=bool)
    size = walls.shape[0]
    if (
        walls.shape != (size, size)
        or size % 2 == 0
        or not walls[0].all()
        or not walls[-1].all()
        or not walls[:, 0].all()
        or not walls[:, -1].all()
    ):
        raise InvalidEnvArgument(
            f"layout_from_ascii: got a {walls.shape} grid; expected an odd square grid "
            f"with a wall ('#') ring around it."
        )
    if colors is None:
        colors = np.empty((size, size, 3), dtype=np.uint8)
        colors[...] = FLOOR_COLOR
        colors[walls] = WALL_PALETTE[np.arange(int(walls.sum())) % len(WALL_PALETTE)]
    else:
        colors = np.array(colors, dtype=np.uint8, copy=True)
    walls.flags.writeable = False
    colors.flags.writeable = False
    return MazeLayout(walls=walls, colors=colors)
