"""The BFS expert: shortest paths to every target, never a wall bump; the oracle's shortest path."""

import gymnasium as gym
import numpy as np
import pytest

import pomdp_plan_bench  # noqa: F401
from pomdp_plan_bench.envs.maze import core
from pomdp_plan_bench.envs.maze.generator import generate_maze, layout_from_ascii
from pomdp_plan_bench.experts import make_expert
from pomdp_plan_bench.experts.maze_bfs import MazeBFSExpert, bfs_distances, next_cell_table, shortest_path_actions


def _true_distance(walls: np.ndarray, a: int, b: int) -> int:
    return bfs_distances(next_cell_table(walls), b)[a]


@pytest.mark.parametrize("size", [9, 15])
def test_expert_reaches_every_goal_by_a_shortest_path_and_never_bumps(size):
    env = gym.make(
        f"MemoryMaze2D-{size}x{size}-v{2 if size == 9 else 1}", mode="explore", split=None, episode_length=600
    )
    goals = 0
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        expert = make_expert(env)
        assert isinstance(expert, MazeBFSExpert)
        expert.reset(env, seed=seed)
        u = env.unwrapped
        walls = u.layout.walls
        leg_start, leg_goal, leg_steps = u.agent_cell, u.goal_cell, 0
        while True:
            before = u.agent_cell
            obs, r, term, trunc, info = env.step(expert.act(obs, info))
            leg_steps += 1
            assert u.agent_cell != before  # never walks into a wall
            if r == 1.0:  # reached the goal it was walking to: by a shortest path
                assert leg_steps == _true_distance(walls, leg_start, leg_goal)
                goals += 1
                leg_start, leg_goal, leg_steps = u.agent_cell, u.goal_cell, 0
            if trunc:
                break
            assert not term
    assert goals > 12 * 20


def test_burn_in_walks_shortest_paths_to_far_targets():
    params = gym.make("MemoryMaze2D-15x15-v1").unwrapped.params
    for seed in range(6):
        rng, _ = gym.utils.seeding.np_random(seed)
        start = core.start_episode(rng, params, seed)
        walls = start.tables.layout.walls
        cells = list(start.context_cells) + [start.cell]
        goals = list(start.context_goals)
        leg = 0
        for t in range(len(goals)):
            if t == 0 or goals[t] != goals[t - 1]:
                leg = t
                d0 = _true_distance(walls, cells[t], goals[t])
                l1 = core.l1_matrix(15)[cells[t]]
                assert l1[goals[t]] > 12 or l1[goals[t]] == l1[~walls.ravel()].max()  # far, or the farthest
            if cells[t + 1] == goals[t]:
                assert t + 1 - leg == d0  # reached by a shortest path


def test_shortest_path_actions_on_a_small_level():
    layout = layout_from_ascii(["#######", "#.....#", "#.###.#", "#.#...#", "#.#.###", "#.....#", "#######"])
    plan = shortest_path_actions(layout.walls, (1, 1), (3, 3))
    assert len(plan) == 8  # two routes of 8 (round the top or the bottom); ties go to the first action: down
    assert plan[0] == 1
    r, c = 1, 1
    for a in plan:
        dr, dc = ((-1, 0), (1, 0), (0, -1), (0, 1))[a]
        r, c = r + dr, c + dc
        assert not layout.walls[r, c]
    assert (r, c) == (3, 3)
    with pytest.raises(ValueError, match="not a floor cell"):
        shortest_path_actions(layout.walls, (0, 0), (3, 3))


def test_shortest_paths_match_bfs_distance_on_random_mazes():
    rng = np.random.default_rng(0)
    for seed in range(20):
        layout = generate_maze(np.random.default_rng(seed), 15)
        floor = np.argwhere(~layout.walls)
        a, b = floor[rng.choice(len(floor), 2, replace=False)]
        plan = shortest_path_actions(layout.walls, tuple(a), tuple(b))
        assert len(plan) == _true_distance(layout.walls, a[0] * 15 + a[1], b[0] * 15 + b[1])


def test_expert_as_oracle_solves_plan_mode_on_the_test_split():
    env = gym.make("MemoryMaze2D-9x9-LongHorizon-v2", split="test")
    expert = make_expert(env)
    for seed in range(20):
        obs, info = env.reset(seed=seed)
        expert.reset(env, seed=seed)
        while True:
            obs, r, term, trunc, info = env.step(expert.act(obs, info))
            if term or trunc:
                break
        assert term and r == 1.0 and info["distance"] == 0
