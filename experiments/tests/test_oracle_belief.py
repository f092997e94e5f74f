"""The oracle-belief diagnostic (experiments/oracle_belief.py): its map tokens say what the map holds."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from oracle_belief import oracle_context

from pomdiffuser.training.data import ObsLayout


def episode_of_a_test_map() -> tuple[dict, dict, ObsLayout]:
    """A plan-mode test episode's first observation, its hidden state and the training layout."""
    env = gymnasium.make("MemoryMaze2D-9x9-v2", split="test", mode="plan", expose_state=True)
    obs, info = env.reset(seed=3)
    env.close()
    return obs, info["state"], ObsLayout.of(env.observation_space, "dataset")


@pytest.mark.integration  # over a few seconds: out of the unit tier
def test_oracle_tokens_hold_the_walls_colors_agent_and_goal_of_a_real_map():
    _, st, layout = episode_of_a_test_map()
    cells = oracle_context(st["walls"][None], st["colors"][None], st["agent"][None], st["goal"][None], layout)[0]
    assert cells.shape == (81, layout.obs_dim)
    feats = cells[:, layout.columns("view")[:6]]
    np.testing.assert_array_equal(feats[:, 0] > 0, st["walls"].reshape(-1))
    np.testing.assert_array_equal(feats[:, 1:4], st["colors"].reshape(-1, 3))
    (r, c), (gr, gc) = st["agent"], st["goal"]
    assert np.flatnonzero(feats[:, 4]).tolist() == [r * 9 + c] and np.flatnonzero(feats[:, 5]).tolist() == [gr * 9 + gc]
    # the 2-D coordinates: absolute, then relative to the agent and to the goal (0..255 over the grid)
    pos = cells[:, layout.columns("view")[6:12]] * 8 / 255
    rows, cols = np.divmod(np.arange(81), 9)
    np.testing.assert_allclose(pos, np.stack([rows, cols, rows - r, cols - c, rows - gr, cols - gc], 1), atol=1e-4)
    assert not cells[:, layout.columns("goal")].any()  # nothing but the twelve features is set


def test_the_odometry_walk_visits_every_cell_and_ends_on_the_agent():
    from oracle_belief import oracle_walk

    agents = np.array([[3, 5], [1, 1], [7, 7]])
    cells, moves, mask = oracle_walk(agents, 9)
    step = {0: -9, 1: 9, 2: -1, 3: 1}  # up, down, left, right as flat-cell offsets
    for (r, c), cs, ms, m in zip(agents, cells, moves, mask):
        cs, ms = cs[m], ms[m]
        path = np.append(cs, r * 9 + c)
        assert set(path.tolist()) == set(range(81))
        assert all(path[j] + step[int(ms[j])] == path[j + 1] for j in range(len(cs)))
        assert not m[: -len(cs)].any() and m[-len(cs) :].all()  # left-padded


def test_view_tokens_are_the_views_seen_from_each_cell():
    from oracle_belief import view_context

    obs, st, layout = episode_of_a_test_map()
    tokens = view_context(st["walls"][None], st["colors"][None], layout)[0]
    r, c = st["agent"]
    np.testing.assert_array_equal(tokens[r * 9 + c, layout.columns("view")].reshape(3, 3, 3), obs["view"])
    assert not tokens[:, layout.columns("goal")].any()
