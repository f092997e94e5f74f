"""MemoryMaze2DEnv: API checks, determinism, plan/explore rules, splits, hidden state, errors, render."""

import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import pomdp_plan_bench  # noqa: F401
from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.envs.maze import core
from pomdp_plan_bench.envs.maze.env import FlattenMazeObservation, MemoryMaze2DEnv, flatten_observation
from pomdp_plan_bench.envs.maze.splits import split_map
from pomdp_plan_bench.errors import EpisodeFinished, InvalidAction, InvalidEnvArgument
from pomdp_plan_bench.experts.maze_bfs import ACTION_DELTAS, shortest_path_actions

IDS = ["MemoryMaze2D-9x9-v2", "MemoryMaze2D-15x15-v1", "MemoryMaze2D-9x9-LongHorizon-v2"]


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("mode", ["plan", "explore"])
def test_check_env_passes_without_warnings(env_id, mode):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(env_id, mode=mode).unwrapped)
        check_env(gym.make(env_id, mode=mode, split=None, expose_state=True).unwrapped)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gym.make(env_id, mode=mode))
    # The only notice allowed is gymnasium's own "this env is wrapped" remark.
    assert all("different from the unwrapped version" in str(w.message) for w in caught), [
        str(w.message) for w in caught
    ]


def test_registered_defaults():
    p9, p15, plh = (gym.make(i).unwrapped.params for i in IDS)
    assert (p9.size, p9.burn_in, p9.goal_threshold, p9.horizon, p9.episode_length) == (9, 100, 8, 64, 5000)
    assert (p15.size, p15.burn_in, p15.goal_threshold, p15.horizon, p15.episode_length) == (15, 300, 12, 128, 10000)
    assert (plh.size, plh.burn_in, plh.goal_threshold, plh.horizon) == (9, 100, 5, 256)
    assert p9.mode == "plan" and p9.split == "train"


def _rollout(env: gym.Env, seed: int, steps: int) -> list:
    obs, info = env.reset(seed=seed)
    out = [obs["view"].tobytes(), obs["goal"].tobytes(), info["distance"]]
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(int(rng.integers(4)))
        out += [obs["view"].tobytes(), obs["goal"].tobytes(), r, term, trunc, info["distance"]]
        if term or trunc:
            obs, info = env.reset()
            out += [obs["view"].tobytes(), info["distance"]]
    return out


@pytest.mark.parametrize("split", ["train", None])
def test_same_seed_same_episode_bit_for_bit(split):
    a = gym.make("MemoryMaze2D-9x9-v2", split=split, expose_state=True)
    b = gym.make("MemoryMaze2D-9x9-v2", split=split, expose_state=True)
    _, ia = a.reset(seed=11)
    _, ib = b.reset(seed=11)
    assert np.array_equal(ia["context"].observations["view"], ib["context"].observations["view"])
    assert np.array_equal(ia["context"].actions, ib["context"].actions)
    for k in ia["state"]:
        assert np.array_equal(ia["state"][k], ib["state"][k])
    assert _rollout(a, 11, 300) == _rollout(b, 11, 300)
    assert _rollout(a, 12, 50) != _rollout(b, 11, 50)


def test_rollout_determinism_across_processes():
    code = (
        "import hashlib, gymnasium, numpy as np, pomdp_plan_bench\n"
        "h = hashlib.sha256()\n"
        "for mode, split in (('plan', 'train'), ('explore', None)):\n"
        "    env = gymnasium.make('MemoryMaze2D-15x15-v1', mode=mode, split=split)\n"
        "    obs, info = env.reset(seed=123)\n"
        "    h.update(obs['view'].tobytes() + obs['goal'].tobytes())\n"
        "    if mode == 'plan': h.update(info['context'].observations['view'].tobytes())\n"
        "    rng = np.random.default_rng(0)\n"
        "    for _ in range(400):\n"
        "        obs, r, te, tr, info = env.step(int(rng.integers(4)))\n"
        "        h.update(obs['view'].tobytes() + obs['goal'].tobytes() + repr((r, te, tr)).encode())\n"
        "        if te or tr: env.reset()\n"
        "print(h.hexdigest())\n"
    )
    outs = [
        subprocess.run(
            [sys.executable, "-c", code],
            check=True,
            capture_output=True,
            text=True,
            env={"PYTHONHASHSEED": str(k), "PATH": ""},
        ).stdout
        for k in (1, 2)
    ]
    assert outs[0] == outs[1] and len(outs[0].strip()) == 64


def test_pickle_mid_episode_continues_identically():
    env = MemoryMaze2DEnv(mode="explore", split=None)
    env.reset(seed=4)
    for a in (0, 1, 2, 3, 3):
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    rng = np.random.default_rng(1)
    for _ in range(200):
        a = int(rng.integers(4))
        x, y = env.step(a), clone.step(a)
        assert np.array_equal(x[0]["view"], y[0]["view"]) and np.array_equal(x[0]["goal"], y[0]["goal"])
        assert x[1:] == y[1:]


def test_split_seed_selects_map_and_split_none_generates():
    env = MemoryMaze2DEnv(split="validation", expose_state=True)
    _, info = env.reset(seed=205)
    assert info["state"]["map_index"] == 5
    assert np.array_equal(info["state"]["walls"], split_map("validation", 9, 5).walls)
    assert np.array_equal(info["state"]["colors"], split_map("validation", 9, 5).colors)
    _, info2 = env.reset(seed=305)  # same map, other start / goal / burn-in
    assert info2["state"]["map_index"] == 5
    env.reset()  # an unseeded reset draws a map index in range
    assert 0 <= env.map_index < 100
    free = MemoryMaze2DEnv(split=None, expose_state=True)
    _, info = free.reset(seed=205)
    assert info["state"]["map_index"] == -1


def test_hidden_state_only_in_info_when_asked():
    obs, info = MemoryMaze2DEnv().reset(seed=0)
    assert set(obs) == {"view", "goal"} and "state" not in info
    env = MemoryMaze2DEnv(expose_state=True)
    obs, info = env.reset(seed=0)
    assert set(obs) == {"view", "goal"}
    assert set(info["state"]) == {"agent", "goal", "walls", "colors", "map_index"}
    assert tuple(info["state"]["agent"]) == env.agent_position and tuple(info["state"]["goal"]) == env.goal_position
    _, _, _, _, info = env.step(0)
    assert "state" in info


def test_views_show_the_map_around_the_agent_and_goal():
    env = MemoryMaze2DEnv(mode="explore", split=None)
    obs, _ = env.reset(seed=9)
    colors = env.layout.colors
    (r, c), (gr, gc) = env.agent_position, env.goal_position
    assert np.array_equal(obs["view"], colors[r - 1 : r + 2, c - 1 : c + 2])
    assert np.array_equal(obs["goal"], colors[gr - 1 : gr + 2, gc - 1 : gc + 2])
    assert (obs["view"][1, 1] == 0).all()  # the agent's own cell shows the (black) floor
    big = MemoryMaze2DEnv(mode="explore", view_size=5)
    obs, _ = big.reset(seed=0)
    assert obs["view"].shape == (5, 5, 3) and obs in big.observation_space


def test_plan_context_is_the_bfs_burn_in_and_ends_at_the_returned_obs():
    params = gym.make("MemoryMaze2D-9x9-v2").unwrapped.params
    for seed in range(5):
        rng, _ = gym.utils.seeding.np_random(seed)
        start = core.start_episode(rng, params, seed)
        rows = start.tables.next_rows
        cells = list(start.context_cells) + [start.cell]
        for t, a in enumerate(start.context_actions):
            assert rows[cells[t]][a] == cells[t + 1] != cells[t]  # the expert never bumps
        env = MemoryMaze2DEnv(expose_state=True)
        obs, info = env.reset(seed=seed)
        ctx = info["context"]
        assert isinstance(ctx, Context) and len(ctx) == 100 and ctx.actions.dtype == np.int64
        assert ctx.observations["view"].shape == (100, 3, 3, 3) and ctx.observations["goal"].dtype == np.uint8
        assert np.array_equal(ctx.observations["view"], start.tables.views[start.context_cells])
        assert np.array_equal(obs["view"], start.tables.views[start.cell])
        assert info["distance"] == np.abs(info["state"]["agent"] - info["state"]["goal"]).sum() > 8


@pytest.mark.parametrize("env_id", IDS)
def test_the_plan_goal_is_a_far_cell_the_burn_in_stood_on(env_id):
    env = gym.make(env_id, split="test", expose_state=True)
    maze = env.unwrapped
    p = maze.params
    for seed in range(20):
        obs, info = env.reset(seed=seed)
        rng, _ = gym.utils.seeding.np_random(seed)
        start = core.start_episode(rng, p, seed)
        assert start.goal == maze.goal_cell and start.goal in set(start.context_cells.tolist())
        assert info["distance"] > p.goal_threshold
        # the goal's view is one of the context's views, as the agent sees it
        assert (info["context"].observations["view"] == obs["goal"]).all(axis=(1, 2, 3)).any()


def test_the_plan_goal_falls_back_to_the_farthest_visited_then_to_any_far_cell():
    tables = core.split_tables("test", 9, 0, 3)
    draw = core.GoalDraw(tables, 8, core.UniformStream(np.random.default_rng(0)))
    floor = tables.floor
    cell = int(floor[0])
    near = [int(c) for c in floor if 0 < core.l1_matrix(9)[cell, c] <= 2]
    goal = core.context_goal(tables, draw, np.array(near + [cell]), cell, 8)
    assert goal in near and core.l1_matrix(9)[cell, goal] == max(core.l1_matrix(9)[cell, near])
    # a burn-in that never left the cell: the explore-mode draw over the whole maze
    goal = core.context_goal(tables, draw, np.array([cell]), cell, 8)
    assert core.l1_matrix(9)[cell, goal] > 8
    assert MemoryMaze2DEnv(burn_in=0).reset(seed=0)[1]["distance"] > 8


def test_plan_oracle_reaches_goal_with_reward_one():
    env = gym.make("MemoryMaze2D-15x15-v1", split="test")
    for seed in range(5):
        env.reset(seed=seed)
        u = env.unwrapped
        plan = shortest_path_actions(u.layout.walls, u.agent_position, u.goal_position)
        for i, a in enumerate(plan):
            _, r, term, trunc, info = env.step(a)
            assert (term, trunc) == (i == len(plan) - 1, False)
        assert r == 1.0 and info["distance"] == 0


def test_plan_wall_bump_terminates_with_eq12_reward():
    env = MemoryMaze2DEnv(size=9)
    env.reset(seed=3)
    r0, c0 = env.agent_position
    a = next(a for a, (dr, dc) in enumerate(ACTION_DELTAS) if env.layout.walls[r0 + dr, c0 + dc])
    _, r, term, trunc, info = env.step(a)
    d = abs(r0 - env.goal_position[0]) + abs(c0 - env.goal_position[1])
    assert term and not trunc and env.agent_position == (r0, c0)
    assert info["distance"] == d and r == pytest.approx((18 - d) / 18)
    with pytest.raises(EpisodeFinished, match="reset"):
        env.step(0)


def test_plan_horizon_truncates_with_eq12_reward():
    env = MemoryMaze2DEnv(size=9, horizon=6)
    env.reset(seed=1)
    r0, c0 = env.agent_position
    a = next(a for a, (dr, dc) in enumerate(ACTION_DELTAS) if not env.layout.walls[r0 + dr, c0 + dc])
    back = {0: 1, 1: 0, 2: 3, 3: 2}[a]
    for t in range(6):
        _, r, term, trunc, info = env.step(a if t % 2 == 0 else back)
        assert not term and trunc == (t == 5)
    assert r == pytest.approx((18 - info["distance"]) / 18) and env.agent_position == (r0, c0)


def test_explore_wall_stays_goal_redraws_far_and_truncates():
    env = MemoryMaze2DEnv(mode="explore", episode_length=300, split=None)
    _, info = env.reset(seed=2)
    assert "context" not in info
    r0, c0 = env.agent_position
    a = next(a for a, (dr, dc) in enumerate(ACTION_DELTAS) if env.layout.walls[r0 + dr, c0 + dc])
    _, r, term, trunc, _ = env.step(a)
    assert env.agent_position == (r0, c0) and (r, term, trunc) == (0.0, False, False)
    steps, goals = 1, 0
    while True:
        plan = shortest_path_actions(env.layout.walls, env.agent_position, env.goal_position)
        for a in plan:
            _, r, term, trunc, info = env.step(a)
            steps += 1
            assert not term
            if trunc:
                break
        if trunc:
            break
        goals += 1
        assert r == 1.0
        dist = info["distance"]
        far = core.l1_matrix(9)[env.agent_cell][np.logical_not(env.unwrapped.layout.walls.ravel())].max()
        assert dist > 8 or dist == far  # far goal, or the farthest cell when none is that far
    assert steps == 300 and goals >= 10


@pytest.mark.parametrize("bad", [4, -1, 1.5, "up", np.array([1, 2]), None, True, np.float32(1)])
def test_invalid_action_raises(bad):
    env = MemoryMaze2DEnv()
    env.reset(seed=0)
    with pytest.raises(InvalidAction, match="action="):
        env.step(bad)


def test_numpy_int_actions_accepted():
    env = MemoryMaze2DEnv(mode="explore")
    env.reset(seed=0)
    for a in (np.int64(1), np.array(2), np.uint8(3)):
        env.step(a)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"sizee": 9}, "sizee"),
        ({"size": 8}, "size=8"),
        ({"size": 3}, "size=3"),
        ({"mode": "train"}, "mode="),
        ({"split": "dev"}, "split="),
        ({"view_size": 4}, "view_size=4"),
        ({"burn_in": -1}, "burn_in=-1"),
        ({"horizon": 0}, "horizon=0"),
        ({"goal_threshold": 2.5}, "goal_threshold"),
        ({"render_mode": "video"}, "video"),
        ({"episode_length": 0}, "episode_length"),
        ({"expose_state": "yes"}, "expose_state"),
    ],
)
def test_bad_kwargs_raise(kwargs, name):
    with pytest.raises(InvalidEnvArgument, match=name):
        MemoryMaze2DEnv(**kwargs)


@pytest.mark.integration  # over a few seconds: out of the unit tier
def test_custom_sizes_and_harder_variants():
    env = MemoryMaze2DEnv(size=11, burn_in=50, goal_threshold=9, horizon=40)
    _, info = env.reset(seed=0)
    assert len(info["context"]) == 50 and info["distance"] > 9
    for size in (5, 7, 21):
        MemoryMaze2DEnv(size=size).reset(seed=0)


def test_render_modes():
    env = MemoryMaze2DEnv(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (9 * 16, 9 * 16, 3) and frame.dtype == np.uint8
    text = MemoryMaze2DEnv(render_mode="ansi")
    text.reset(seed=0)
    lines = text.render().splitlines()
    assert (
        len(lines) == 9 and sum(line.count("A") for line in lines) == 1 and sum(line.count("G") for line in lines) == 1
    )


def test_flat_observation_layout():
    env = FlattenMazeObservation(gym.make("MemoryMaze2D-9x9-v2"))
    obs, info = env.reset(seed=0)
    assert obs["view"].shape == (27,) and obs in env.observation_space
    raw = env.unwrapped
    r, c = raw.agent_position
    assert np.array_equal(obs["view"], raw.layout.colors[r - 1 : r + 2, c - 1 : c + 2].reshape(27))
    flat_ctx = flatten_observation(info["context"].observations)
    assert flat_ctx["view"].shape == (100, 27) and flat_ctx["goal"].shape == (100, 27)
