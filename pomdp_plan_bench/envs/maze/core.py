"""The numpy core shared by `MemoryMaze2DEnv` and `MemoryMaze2DVectorEnv` (STYLE pattern 3).

Everything an episode needs is computed once, at reset, into lookup tables (:class:`MazeTables`):
the cell each action leads to, the RGB view seen from each cell, and for each cell the walkable
cells far enough to be a new goal. A step is then a table lookup in both shells (Python indexing in
the single env, one fancy-indexing gather over all envs in the vector env). The episode start
(maze choice, start cell, burn-in, goal) is :func:`start_episode`, which both shells call, so a
vector rollout equals the single-env rollout under the same seeds.

Cells are flat indices ``row * size + col``. Actions: 0 up, 1 down, 2 left, 3 right.
The step rule is written once here: the move is the `next_cell` table, a reached goal is replaced by
a :class:`GoalDraw`, and :func:`plan_outcome` gives the plan-mode reward and episode end for Python
scalars and numpy batches alike. The single env, the vector env and the burn-in all use them (the
single env inlines `explore_step`'s two lines for speed; a test holds it to the function).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from pomdp_plan_bench.contract import Context, check_mode
from pomdp_plan_bench.envs.maze.generator import MazeLayout, check_size, generate_maze
from pomdp_plan_bench.envs.maze.splits import (
    check_split,
    check_split_size,
    split_map,
    split_size,
)
from pomdp_plan_bench.errors import InvalidEnvArgument
from pomdp_plan_bench.experts.maze_bfs import ACTION_DELTAS, bfs_distances, greedy_action

ACTION_NAMES: tuple[str, ...] = ("up", "down", "left", "right")
# Color of view cells that fall outside the map (only for view_size > 3).
VOID_COLOR: tuple[int, int, int] = (96, 96, 96)
UNIFORM_CHUNK = 64
# Burn-ins a plan-mode reset draws (a new start cell and walk each) until one ends L1 > goal_threshold
# from a cell it stood on, so the goal can be far and seen; 9x9 needs one in 1.7 on average, 15x15 1.03.
MAX_BURN_IN_DRAWS = 64

# Paper defaults per size: burn-in context length, goal L1 threshold, episode length (B.2);
# planning horizon is the suite's own choice (the paper does not state it).
PAPER_DEFAULTS: dict[int, dict[str, int]] = {
    9: {"burn_in": 100, "goal_threshold": 8, "horizon": 64, "episode_length": 5000},
    15: {"burn_in": 300, "goal_threshold": 12, "horizon": 128, "episode_length": 10000},
}


@dataclass(frozen=True)
class MazeParams:
    """The validated kwargs of a MemoryMaze2D env (shared by the single and vector env)."""

    size: int
    view_size: int
    burn_in: int
    goal_threshold: int
    horizon: int
    mode: str
    split: str | None
    episode_length: int

    @property
    def cells(self) -> int:
        return self.size * self.size


def default_params(size: int) -> dict[str, int]:
    """The defaults for a maze of `size`: the paper's for 9 and 15, else scaled between them."""
    if size in PAPER_DEFAULTS:
        return dict(PAPER_DEFAULTS[size])
    rooms = ((size - 1) // 2) ** 2
    max_l1 = 2 * (size - 3)  # farthest pair of interior cells
    frac = (size - 9) / 6  # 0 at 9x9, 1 at 15x15
    return {
        "burn_in": round(6.25 * rooms),  # 16 rooms -> 100, 49 rooms -> ~300
        "goal_threshold": max(1, min(max_l1 - 1, round(8 + 4 * frac))),
        "horizon": max(16, round(64 + 64 * frac)),
        "episode_length": max(1000, round(5000 + 5000 * frac)),
    }


def _check_int(env_name: str, name: str, value: object, low: int, hint: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise InvalidEnvArgument(f"{env_name}: {name}={value!r} is invalid; expected an int >= {low} ({hint}).")
    return int(value)


def make_params(
    env_name: str,
    size: object,
    view_size: object,
    burn_in: object,
    goal_threshold: object,
    horizon: object,
    mode: str,
    split: object,
    episode_length: object,
) -> MazeParams:
    """Validate the env kwargs (None means the default for `size`) into a MazeParams."""
    size = check_size(size, env_name)
    defaults = default_params(size)
    view_size = _check_int(env_name, "view_size", view_size, 1, "an odd width of the square view, e.g. 3")
    if view_size % 2 == 0:
        raise InvalidEnvArgument(
            f"{env_name}: view_size={view_size} is even; expected an odd int (the agent sits at the center), e.g. 3."
        )
    values = {}
    for name, value, low, hint in (
        ("burn_in", burn_in, 0, "context steps the expert walks at reset in plan mode"),
        ("goal_threshold", goal_threshold, 0, "a new goal is drawn at L1 distance above it"),
        ("horizon", horizon, 1, "plan-mode steps before truncation"),
        ("episode_length", episode_length, 1, "explore-mode steps before truncation"),
    ):
        values[name] = defaults[name] if value is None else _check_int(env_name, name, value, low, hint)
    split = check_split(split, env_name)
    check_split_size(split, size, env_name)
    mode = check_mode(env_name, mode)
    return MazeParams(size=size, view_size=view_size, mode=mode, split=split, **values)


@lru_cache(maxsize=16)
def l1_matrix(size: int) -> np.ndarray:
    """(cells, cells) int64 L1 distance between every pair of cells of a size x size grid."""
    r, c = np.divmod(np.arange(size * size), size)
    d = np.abs(r[:, None] - r[None, :]) + np.abs(c[:, None] - c[None, :])
    d.flags.writeable = False
    return d


@lru_cache(maxsize=16)
def l1_lists(size: int) -> list[list[int]]:
    """:func:`l1_matrix` as nested Python lists (fast scalar lookups in the single env)."""
    return l1_matrix(size).tolist()


def partial_reward(distance: float | np.ndarray, size: int) -> float | np.ndarray:
    """The paper's eq. 12 reward for an episode that ends away from the goal: (2*size - L1) / (2*size)."""
    return (2 * size - distance) / (2 * size)


@dataclass(eq=False)
class MazeTables:
    """Per-maze lookup tables (read-only arrays; the `far` cache fills as thresholds are used).

    next_cell: (cells, 4) int64, the cell each action leads to (the same cell into a wall).
    next_rows: next_cell as a list of tuples (the BFS and the single env index it from Python).
    views: (cells, v, v, 3) uint8, the RGB view centred on each cell.
    view_list: views as a list of per-cell arrays (one list index per step in the single env).
    floor: (F,) int64 floor cells, ascending.  walkable: (cells,) bool.
    """

    layout: MazeLayout
    next_cell: np.ndarray
    next_rows: list[tuple[int, ...]]
    views: np.ndarray
    view_list: list[np.ndarray]
    floor: np.ndarray
    walkable: np.ndarray
    far: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    def far_cells(self, threshold: int) -> tuple[np.ndarray, np.ndarray]:
        """(candidates (cells, K) int16, counts (cells,) int64) of goal cells for each agent cell.

        Row `cell` lists, ascending, the walkable cells at L1 distance > threshold from it; where
        there are none (a central cell with a large threshold) the farthest walkable cells instead.
        """
        if threshold not in self.far:
            d = l1_matrix(self.layout.size)[self.floor]  # (F, cells)
            dw = np.where(self.walkable, d, -1)
            mask = dw > threshold
            none = ~mask.any(axis=1)
            if none.any():  # fall back to the farthest walkable cells
                mask[none] = dw[none] == dw[none].max(axis=1, keepdims=True)
            counts = np.zeros(self.walkable.shape[0], dtype=np.int64)
            counts[self.floor] = mask.sum(axis=1)
            rows, cols = np.nonzero(mask)  # row-major: cols ascending within each row
            slot = (np.cumsum(mask, axis=1) - 1)[rows, cols]
            cand = np.zeros((self.walkable.shape[0], int(counts.max())), dtype=np.int16)
            cand[self.floor[rows], slot] = cols
            cand.flags.writeable = False
            counts.flags.writeable = False
            self.far[threshold] = (cand, counts)
        return self.far[threshold]


def build_tables(layout: MazeLayout, view_size: int) -> MazeTables:
    """The lookup tables of one maze for views of `view_size`."""
    size = layout.size
    cells = size * size
    walls = layout.walls
    idx = np.arange(cells)
    r, c = np.divmod(idx, size)
    next_cell = np.empty((cells, 4), dtype=np.int64)
    for a, (dr, dc) in enumerate(ACTION_DELTAS):
        rr, cc = np.clip(r + dr, 0, size - 1), np.clip(c + dc, 0, size - 1)
        ok = ~walls[r, c] & ~walls[rr, cc] & ((rr != r) | (cc != c))
        next_cell[:, a] = np.where(ok, rr * size + cc, idx)
    next_cell.flags.writeable = False

    pad = view_size // 2
    padded = np.empty((size + 2 * pad, size + 2 * pad, 3), dtype=np.uint8)
    padded[...] = VOID_COLOR
    padded[pad : pad + size, pad : pad + size] = layout.colors
    # (size, size, 3, v, v) windows -> (cells, v, v, 3); the centre is the cell itself (floor for the agent).
    windows = sliding_window_view(padded, (view_size, view_size), axis=(0, 1))
    views = np.ascontiguousarray(windows.transpose(0, 1, 3, 4, 2)).reshape(cells, view_size, view_size, 3)
    views.flags.writeable = False
    walkable = ~walls.ravel()
    walkable.flags.writeable = False
    floor = np.flatnonzero(walkable)
    floor.flags.writeable = False
    return MazeTables(
        layout=layout,
        next_cell=next_cell,
        next_rows=[tuple(row) for row in next_cell.tolist()],
        views=views,
        view_list=list(views),
        floor=floor,
        walkable=walkable,
    )


@lru_cache(maxsize=512)  # ~100 KB a 15x15 table set; enough for a vector env's live maps
def split_tables(split: str, size: int, index: int, view_size: int) -> MazeTables:
    """Cached tables of a split map (a fixed map is reused across many episodes)."""
    return build_tables(split_map(split, size, index), view_size)


class UniformStream:
    """Uniform [0, 1) draws for goal selection, taken from `rng` in chunks of UNIFORM_CHUNK.

    The chunks are part of the canonical numbers: an unseeded reset continues the same generator,
    so drawing one uniform at a time would change every later episode (and the datasets' checksums).
    """

    __slots__ = ("buffer", "position", "rng")

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.buffer = rng.random(UNIFORM_CHUNK)  # (UNIFORM_CHUNK,) float64
        self.position = 0

    def next(self) -> float:
        """The next uniform; refills the chunk from the generator when it is used up."""
        if self.position == UNIFORM_CHUNK:
            self.buffer = self.rng.random(UNIFORM_CHUNK)
            self.position = 0
        u = float(self.buffer[self.position])
        self.position += 1
        return u


class GoalDraw:
    """An episode's far-goal draws: a uniform picks one of the candidates of `MazeTables.far_cells`."""

    __slots__ = ("candidates", "counts", "stream")

    def __init__(self, tables: MazeTables, threshold: int, stream: UniformStream) -> None:
        self.candidates, self.counts = tables.far_cells(threshold)
        self.stream = stream

    def __call__(self, cell: int) -> int:
        """A new goal for an agent at `cell`."""
        return int(self.candidates[cell, int(self.stream.next() * int(self.counts[cell]))])


def explore_step(rows: list[tuple[int, ...]], draw: GoalDraw, cell: int, goal: int, action: int) -> tuple[int, int]:
    """Explore dynamics: (next cell, goal after it); a wall keeps the agent in place, a reached goal is redrawn."""
    nxt = rows[cell][action]
    return nxt, (draw(nxt) if nxt == goal else goal)


def plan_outcome(reached: Any, bumped: Any, timed_out: Any, distance: Any, size: int) -> tuple[Any, Any, Any]:
    """Plan-mode (reward, terminated, truncated) for Python bools or numpy bool arrays alike.

    Reaching the goal pays 1 and terminates; walking into a wall terminates and running past the
    horizon truncates, both paying eq. 12 at the final distance; any other step pays 0.
    """
    terminated = reached | bumped
    truncated = timed_out > terminated  # timed out and not already ended (`>` is "and not" on bools)
    reward = 1.0 * reached + ((terminated | truncated) > reached) * partial_reward(distance, size)
    return reward, terminated, truncated


@dataclass
class EpisodeStart:
    """Where an episode begins after reset: the maze, agent and goal cells, the burn-in."""

    tables: MazeTables
    map_index: int  # -1 for split=None
    cell: int
    goal: int
    draw: GoalDraw  # the episode's later goal draws continue its uniform stream
    context_cells: np.ndarray  # (N,) int64 agent cell at each context step
    context_goals: np.ndarray  # (N,) int64 goal cell at each context step
    context_actions: np.ndarray  # (N,) int64


def start_episode(rng: np.random.Generator, params: MazeParams, seed: int | None) -> EpisodeStart:
    """Choose the maze, start cell and goal from `rng`; in plan mode run the BFS expert's burn-in.

    With a split, a seeded reset uses map ``seed % split_size``; an unseeded one draws the map index
    from `rng`. With split=None the maze itself is generated from `rng`.
    """
    if params.split is None:
        map_index = -1
        tables = build_tables(generate_maze(rng, params.size), params.view_size)
    else:
        n = split_size(params.split)
        map_index = int(seed) % n if seed is not None else int(rng.integers(n))
        tables = split_tables(params.split, params.size, map_index, params.view_size)
    n_ctx = params.burn_in if params.mode == "plan" else 0
    for _ in range(MAX_BURN_IN_DRAWS):
        cell = int(tables.floor[rng.integers(len(tables.floor))])
        draw = GoalDraw(tables, params.goal_threshold, UniformStream(rng))
        goal = draw(cell)
        cells, goals, actions, end = burn_in(tables.next_rows, draw, cell, goal, n_ctx)
        if not n_ctx or far_visited(cells, end, params).size:
            break
    if n_ctx:
        cell = end
        goal = context_goal(tables, draw, cells, cell, params.goal_threshold)  # the goal to plan for
    return EpisodeStart(
        tables=tables,
        map_index=map_index,
        cell=cell,
        goal=goal,
        draw=draw,
        context_cells=cells,
        context_goals=goals,
        context_actions=actions,
    )


def burn_in(
    rows: list[tuple[int, ...]], draw: GoalDraw, cell: int, goal: int, steps: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The BFS expert in explore dynamics for `steps` steps: (cells, goals, actions) (steps,) int64 each,
    and the cell it ends on. It walks to the goal, draws a new far goal there, and repeats."""
    cells = np.empty(steps, dtype=np.int64)
    goals = np.empty(steps, dtype=np.int64)
    actions = np.empty(steps, dtype=np.int64)
    if not steps:
        return cells, goals, actions, cell
    dist = bfs_distances(rows, goal)
    for t in range(steps):
        a = greedy_action(rows, dist, cell)
        cells[t], goals[t], actions[t] = cell, goal, a
        cell, next_goal = explore_step(rows, draw, cell, goal, a)
        if next_goal != goal:
            goal = next_goal
            dist = bfs_distances(rows, goal)
    return cells, goals, actions, cell


def far_visited(visited: np.ndarray, cell: int, params: MazeParams) -> np.ndarray:
    """The cells of `visited` at L1 distance > goal_threshold from `cell`, ascending and distinct."""
    candidates = np.unique(visited)
    return candidates[l1_matrix(params.size)[cell, candidates] > params.goal_threshold]


def context_goal(tables: MazeTables, draw: GoalDraw, visited: np.ndarray, cell: int, threshold: int) -> int:
    """The plan-mode goal: a cell the agent stood on in the burn-in, at L1 distance > `threshold`.

    The paper sized the burn-in so that the context suffices to reach any goal (B.2). Drawing the
    goal among the burn-in's own cells makes that hold by construction: the goal's view is one of
    the context's views, and the walked trajectory is a route to it over floor the context showed.
    One uniform from the episode's stream picks among those cells (ascending). `start_episode` redraws
    a burn-in that leaves none far enough (up to MAX_BURN_IN_DRAWS); should all of them, the farthest
    cells it stood on are the candidates, and with none (it never left `cell`) the explore-mode draw.
    """
    candidates = np.unique(visited)  # (K,) ascending
    distance = l1_matrix(tables.layout.size)[cell, candidates]
    far = candidates[distance > threshold]
    if not len(far):
        moved = distance > 0
        far = candidates[moved & (distance == distance.max(initial=0))]
    if not len(far):
        return draw(cell)
    return int(far[int(draw.stream.next() * len(far))])


def make_context(start: EpisodeStart) -> Context:
    """The burn-in as a Context: observations {"view": (N,v,v,3), "goal": (N,v,v,3)} uint8, actions (N,) int64."""
    views = start.tables.views
    return Context(
        observations={"view": views[start.context_cells], "goal": views[start.context_goals]},
        actions=start.context_actions.copy(),
    )


def hidden_state(tables: MazeTables, cell: int, goal: int, map_index: int) -> dict[str, Any]:
    """The privileged state for info["state"] (fresh arrays: callers may keep or modify them)."""
    size = tables.layout.size
    return {
        "agent": np.array(divmod(cell, size), dtype=np.int64),  # (2,) row, col
        "goal": np.array(divmod(goal, size), dtype=np.int64),  # (2,) row, col
        "walls": tables.layout.walls.copy(),  # (size, size) bool
        "colors": tables.layout.colors.copy(),  # (size, size, 3) uint8
        "map_index": np.int64(map_index),  # -1 for split=None
    }
