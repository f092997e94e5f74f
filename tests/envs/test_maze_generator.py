"""generate_maze: odd sizes, outer walls, every floor cell reachable, loops, colors, determinism."""

from collections import deque

import numpy as np
import pytest

from pomdp_plan_bench.envs.maze.generator import FLOOR_COLOR, WALL_PALETTE, generate_maze, layout_from_ascii
from pomdp_plan_bench.errors import InvalidEnvArgument


def _floor_graph(walls: np.ndarray) -> tuple[set, set]:
    size = walls.shape[0]
    nodes = {(r, c) for r in range(size) for c in range(size) if not walls[r, c]}
    edges = {
        frozenset(((r, c), (r + dr, c + dc)))
        for (r, c) in nodes
        for dr, dc in ((1, 0), (0, 1))
        if (r + dr, c + dc) in nodes
    }
    return nodes, edges


def _reachable(walls: np.ndarray, start: tuple[int, int]) -> set:
    seen, queue = {start}, deque([start])
    while queue:
        r, c = queue.popleft()
        for nb in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if not walls[nb] and nb not in seen:
                seen.add(nb)
                queue.append(nb)
    return seen


@pytest.mark.parametrize("size", [5, 9, 15, 21])
def test_mazes_are_walled_connected_and_have_loops(size):
    for seed in range(25):
        layout = generate_maze(np.random.default_rng(seed), size)
        walls = layout.walls
        assert walls.shape == (size, size) and walls.dtype == bool
        assert walls[0].all() and walls[-1].all() and walls[:, 0].all() and walls[:, -1].all()
        assert walls[::2, ::2].all()  # pillars between rooms stay walls
        nodes, edges = _floor_graph(walls)
        assert _reachable(walls, (1, 1)) == nodes  # every floor cell reachable
        assert len(edges) > len(nodes) - 1  # more edges than a tree: at least one loop, > 1 route


def test_colors_floor_fixed_walls_from_palette_and_varied():
    layout = generate_maze(np.random.default_rng(3), 9)
    assert (layout.colors[~layout.walls] == FLOOR_COLOR).all()
    palette = {tuple(c) for c in WALL_PALETTE.tolist()}
    wall_colors = {tuple(c) for c in layout.colors[layout.walls].tolist()}
    assert wall_colors <= palette and len(wall_colors) >= 4
    assert not layout.walls.flags.writeable and not layout.colors.flags.writeable


def test_same_generator_state_same_maze_bit_for_bit_and_seeds_differ():
    a = generate_maze(np.random.default_rng(7), 15)
    b = generate_maze(np.random.default_rng(7), 15)
    c = generate_maze(np.random.default_rng(8), 15)
    assert a == b and a.walls.tobytes() == b.walls.tobytes() and a.colors.tobytes() == b.colors.tobytes()
    assert a != c


@pytest.mark.parametrize("size", [3, 4, 8, 10, 1, -9, 9.0, "9", True])
def test_impossible_sizes_raise(size):
    with pytest.raises(InvalidEnvArgument, match="size="):
        generate_maze(np.random.default_rng(0), size)


def test_layout_from_ascii_and_bad_grid():
    layout = layout_from_ascii(["#####", "#...#", "#.#.#", "#...#", "#####"])
    assert layout.size == 5 and layout.walls.sum() == 17
    with pytest.raises(InvalidEnvArgument):
        layout_from_ascii(["####", "#..#", "#..#", "####"])
