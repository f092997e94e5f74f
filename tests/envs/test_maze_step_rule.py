"""The maze step rule in `core`: one function gives the same outcome for Python scalars and numpy batches."""

from __future__ import annotations

import itertools

import numpy as np
from gymnasium.utils import seeding

from pomdp_plan_bench.envs.maze import core


def test_plan_outcome_agrees_on_scalars_and_batches() -> None:
    """Every (reached, bumped, timed out) case: the scalar call equals the batched call, row by row."""
    cases = [c for c in itertools.product((False, True), repeat=3) if not (c[0] and c[1])]  # goal != wall bump
    distance = [0 if reached else 5 for reached, _, _ in cases]
    batch = core.plan_outcome(*(np.array(column) for column in zip(*cases)), np.array(distance), 9)
    for row, ((reached, bumped, timed_out), d) in enumerate(zip(cases, distance)):
        reward, terminated, truncated = core.plan_outcome(reached, bumped, timed_out, d, 9)
        assert (reward, terminated, truncated) == (batch[0][row], batch[1][row], batch[2][row])
        assert terminated == (reached or bumped) and truncated == (timed_out and not terminated)
        ended = terminated or truncated
        assert reward == (1.0 if reached else core.partial_reward(d, 9) if ended else 0.0)


def test_explore_step_redraws_a_reached_goal_only() -> None:
    """A step onto the goal draws a far new goal; any other step keeps it."""
    start = core.start_episode(
        np.random.default_rng(0), core.make_params("t", 9, 3, 0, 8, 64, "explore", "train", 5000), 0
    )
    rows = start.tables.next_rows
    cell = start.cell
    action = next(a for a in range(4) if rows[cell][a] != cell)
    nxt = rows[cell][action]
    other = start.goal if start.goal != nxt else cell
    assert core.explore_step(rows, start.draw, cell, other, action) == (nxt, other)
    nxt2, goal = core.explore_step(rows, start.draw, cell, nxt, action)
    assert nxt2 == nxt and goal != nxt and core.l1_matrix(9)[nxt, goal] > 8


def test_the_single_env_steps_as_explore_step() -> None:
    """MemoryMaze2DEnv inlines core.explore_step for speed; its explore rollout is the function's."""
    from pomdp_plan_bench.envs.maze.env import MemoryMaze2DEnv

    env = MemoryMaze2DEnv(mode="explore")
    env.reset(seed=3)
    start = core.start_episode(seeding.np_random(3)[0], env.params, 3)  # the generator reset(seed=3) makes
    assert (start.cell, start.goal) == (env.agent_cell, env.goal_cell)
    cell, goal = start.cell, start.goal
    for action in np.random.default_rng(1).integers(0, 4, 3000).tolist():
        env.step(action)
        cell, goal = core.explore_step(start.tables.next_rows, start.draw, cell, goal, action)
        assert (cell, goal) == (env.agent_cell, env.goal_cell)
