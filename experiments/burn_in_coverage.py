"""How much of each maze's goal space the burn-in makes solvable, and what the context-oracle scores.

For every test map of each released maze id (and optionally other burn-in lengths) it runs a
plan-mode reset and measures, from the episode's own context:

* ``whole-maze goal``: the rule before the released ids, replayed from the same seed: the first
  burn-in, then a goal drawn over the whole maze; the share of episodes whose goal the context
  makes solvable: its view is found in the map the context-oracle rebuilds
  (``maze_map.reconstruct`` + ``find_goal``) and a route runs to it over floor the context showed
  (``bfs_path``), within the horizon.
* ``any far goal``: from the env's own contexts, the share of far cells (L1 > goal_threshold from
  the agent) that pass the same test.
* ``the env's goal``: the same test on the goal the env drew (by construction 1.0 on the released ids).
* ``context-oracle``: its success rate playing the episode.

    python experiments/burn_in_coverage.py                       # the released ids, 100 test maps each
    python experiments/burn_in_coverage.py --burn-in 200 300 500  # the same at other burn-in lengths
"""

from __future__ import annotations

import argparse
from typing import Any

import gymnasium as gym
import numpy as np

import pomdp_plan_bench  # noqa: F401  (registers the ids)
from pomdp_plan_bench.agents import maze_map
from pomdp_plan_bench.agents.context_oracle import MazeContextOracle
from pomdp_plan_bench.envs.maze import core
from pomdp_plan_bench.envs.maze.core import l1_matrix
from pomdp_plan_bench.scoring.protocol import TaskSpec

IDS = ("MemoryMaze2D-9x9-v2", "MemoryMaze2D-15x15-v1", "MemoryMaze2D-9x9-LongHorizon-v2")


def solvable(rmap: maze_map.RelativeMap, goal_view: np.ndarray, target: tuple[int, int], horizon: int) -> bool:
    """Whether the context-oracle's map finds `target` from `goal_view` and a known route within `horizon`."""
    found = maze_map.find_goal(rmap, goal_view)
    if found != target:
        return False
    path = maze_map.bfs_path(rmap, rmap.agent, found)
    return path is not None and 0 < len(path) <= horizon


def measure(env_id: str, episodes: int, burn_in: int | None) -> dict[str, float]:
    kwargs: dict[str, Any] = {"split": "test", "expose_state": True}
    if burn_in is not None:
        kwargs["burn_in"] = burn_in
    env = gym.make(env_id, **kwargs)
    maze: Any = env.unwrapped
    params = maze.params
    spec = TaskSpec(env_id, kwargs, env.observation_space, env.action_space, params.horizon, True, "maze")
    oracle = MazeContextOracle(spec)
    any_far, own, wins, whole = [], [], [], []
    for seed in range(episodes):
        whole.append(float(whole_maze_goal_solvable(params, seed)))
        obs, info = env.reset(seed=seed)
        context = info["context"]
        views = np.asarray(context.observations["view"])
        rmap = maze_map.reconstruct(views, np.asarray(context.actions), obs["view"])
        size = params.size
        # Relative map coordinates are offsets from the first context cell.
        cell_views = np.asarray(maze._require_tables().views)  # (cells, 3, 3, 3): privileged, measurement only
        origin = divmod(int(_first_cell(maze, views, rmap)), size)
        agent = maze.agent_cell
        far = np.flatnonzero(maze.layout.walls.ravel() == 0)
        far = far[l1_matrix(size)[agent, far] > params.goal_threshold]
        hits = [
            solvable(rmap, cell_views[c], (c // size - origin[0], c % size - origin[1]), params.horizon) for c in far
        ]
        any_far.append(float(np.mean(hits)) if hits else 0.0)
        g = maze.goal_cell
        own.append(float(solvable(rmap, cell_views[g], (g // size - origin[0], g % size - origin[1]), params.horizon)))
        oracle.reset(seed)
        plan = oracle.plan(context, obs, obs["goal"])
        success = 0.0
        for action in plan.actions:
            obs, _, terminated, truncated, info = env.step(int(action))
            if terminated or truncated:
                success = float(info["distance"] == 0)
                break
        wins.append(success)
    env.close()
    n = len(wins)
    return {
        "whole": float(np.mean(whole)),
        "any_far": float(np.mean(any_far)),
        "own": float(np.mean(own)),
        "oracle": float(np.mean(wins)),
        "oracle_se": float(np.std(wins, ddof=1) / np.sqrt(n)) if n > 1 else 0.0,
        "burn_in": float(params.burn_in),
        "n": float(n),
    }


def whole_maze_goal_solvable(params: core.MazeParams, seed: int) -> bool:
    """Replay reset(seed) under the rule before the released ids (one burn-in, a goal over the whole maze)."""
    rng, _ = gym.utils.seeding.np_random(seed)
    assert params.split is not None
    tables = core.split_tables(params.split, params.size, seed % 100, params.view_size)
    cell = int(tables.floor[rng.integers(len(tables.floor))])
    draw = core.GoalDraw(tables, params.goal_threshold, core.UniformStream(rng))
    cells, _, actions, end = core.burn_in(tables.next_rows, draw, cell, draw(cell), params.burn_in)
    goal = draw(end)
    rmap = maze_map.reconstruct(tables.views[cells], actions, tables.views[end])
    size = params.size
    origin = (cells[0] // size, cells[0] % size)
    return solvable(rmap, tables.views[goal], (goal // size - origin[0], goal % size - origin[1]), params.horizon)


def _first_cell(maze: Any, views: np.ndarray, rmap: maze_map.RelativeMap) -> int:
    """The cell the context started on: the agent's cell minus the map's dead-reckoned offset."""
    size = maze.params.size
    row, col = divmod(maze.agent_cell, size)
    return (row - rmap.agent[0]) * size + (col - rmap.agent[1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ids", nargs="+", default=list(IDS))
    parser.add_argument("--episodes", type=int, default=100, help="test maps (seeds 0 .. N-1)")
    parser.add_argument("--burn-in", type=int, nargs="*", default=[], help="extra burn-in lengths to measure")
    args = parser.parse_args()
    print(
        "| id | burn-in | whole-maze goal solvable (the rule before) | any far goal solvable "
        "| the env's goal solvable | context-oracle success (± s.e.) | n |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|")
    for env_id in args.ids:
        for burn_in in [None, *args.burn_in]:
            m = measure(env_id, args.episodes, burn_in)
            print(
                f"| {env_id} | {m['burn_in']:.0f}{'' if burn_in is not None else ' (registered)'} | "
                f"{m['whole']:.2f} | {m['any_far']:.2f} | {m['own']:.2f} | {m['oracle']:.3f} ± {m['oracle_se']:.3f} | {m['n']:.0f} |"
            )


if __name__ == "__main__":
    main()
