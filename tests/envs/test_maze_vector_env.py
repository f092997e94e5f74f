"""MemoryMaze2DVectorEnv: equal to SyncVectorEnv over single envs (obs, rewards, flags, infos), autoreset."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import pomdp_plan_bench  # noqa: F401
from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.envs.maze.vector_env import MemoryMaze2DVectorEnv
from pomdp_plan_bench.errors import EpisodeFinished, InvalidAction, InvalidEnvArgument
from pomdp_plan_bench.experts import make_expert

IDS = ["MemoryMaze2D-9x9-v2", "MemoryMaze2D-15x15-v1", "MemoryMaze2D-9x9-LongHorizon-v2"]


def same(a, b) -> bool:
    """Exact equality of nested obs / info structures (Context and object arrays included)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, Context):
        return same(a.observations, b.observations) and same(a.actions, b.actions)
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        if a.dtype != b.dtype or a.shape != b.shape:
            return False
        if a.dtype == object:
            return all(same(x, y) for x, y in zip(a.ravel(), b.ravel()))
        return bool(np.array_equal(a, b))
    return bool(a == b)


def _pair(env_id, n, autoreset=AutoresetMode.NEXT_STEP, **kwargs):
    sync = gym.make_vec(
        env_id, num_envs=n, vectorization_mode="sync", vector_kwargs={"autoreset_mode": autoreset}, **kwargs
    )
    native = gym.make_vec(
        env_id, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=autoreset, **kwargs
    )
    return sync, native


def _compare(sync, native, steps, seed, expert=False):
    out_s, out_n = sync.reset(seed=seed), native.reset(seed=seed)
    assert same(out_s, out_n)
    rng = np.random.default_rng(seed)
    experts = [make_expert(e) for e in sync.envs] if expert else None
    if expert:
        for e, x in zip(sync.envs, experts):
            x.reset(e)
    ended = reward = 0
    for _ in range(steps):
        if expert:
            actions = np.array(
                [x.act(None, {}) if e.unwrapped._done is False else 0 for e, x in zip(sync.envs, experts)],
                dtype=np.int64,
            )
        else:
            actions = rng.integers(0, 4, sync.num_envs)
        out_s, out_n = sync.step(actions), native.step(actions)
        assert same(out_s, out_n)
        ended += int((out_s[2] | out_s[3]).sum())
        reward += float(out_s[1].sum())
    return ended, reward


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("mode", ["plan", "explore"])
def test_native_equals_sync_random_actions(env_id, mode):
    kwargs = {"mode": mode, "expose_state": True}
    if mode == "explore":
        kwargs["episode_length"] = 40
    sync, native = _pair(env_id, 5, **kwargs)
    ended, _ = _compare(sync, native, 120, seed=3)
    assert ended > 5  # autoresets happened and matched


@pytest.mark.parametrize("split", ["train", None])
def test_native_equals_sync_expert_explore_with_goal_redraws(split):
    sync, native = _pair("MemoryMaze2D-9x9-v2", 6, mode="explore", split=split, episode_length=700)
    ended, goals = _compare(sync, native, 800, seed=21, expert=True)
    # Goals were reached and redrawn often enough to refill the 64-uniform buffers; episodes truncated.
    assert goals > 6 * 64 and ended == 6


def test_native_equals_sync_same_step_autoreset():
    sync, native = _pair("MemoryMaze2D-9x9-v2", 4, autoreset=AutoresetMode.SAME_STEP, expose_state=True)
    assert _compare(sync, native, 80, seed=5)[0] > 5


def test_disabled_autoreset_needs_masked_reset():
    env = MemoryMaze2DVectorEnv(num_envs=3, horizon=1, autoreset_mode="Disabled")
    env.reset(seed=0)
    env.step(np.zeros(3, dtype=np.int64))  # horizon 1: every env ends
    with pytest.raises(EpisodeFinished, match="DISABLED"):
        env.step(np.zeros(3, dtype=np.int64))
    env.reset(options={"reset_mask": np.array([True, True, True])})
    env.step(np.zeros(3, dtype=np.int64))


def test_step_before_reset_raises_like_the_single_env():
    env = MemoryMaze2DVectorEnv(num_envs=3)
    with pytest.raises(EpisodeFinished, match="reset"):
        env.step(np.zeros(3, dtype=np.int64))
    env.reset(seed=0, options={"reset_mask": np.array([True, False, True])})
    with pytest.raises(EpisodeFinished, match="reset"):  # env 1 never started
        env.step(np.zeros(3, dtype=np.int64))
    env.reset(seed=0)
    env.step(np.zeros(3, dtype=np.int64))
    with pytest.raises(EpisodeFinished, match="reset"):
        gym.make_vec("MemoryMaze2D-9x9-v2", num_envs=2, vectorization_mode="vector_entry_point").step(
            np.zeros(2, dtype=np.int64)
        )


def test_make_vec_256_native_runs_and_spaces_match():
    env = gym.make_vec("MemoryMaze2D-9x9-v2", num_envs=256, vectorization_mode="vector_entry_point", mode="explore")
    assert (
        isinstance(env.unwrapped, MemoryMaze2DVectorEnv) and env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    )
    obs, info = env.reset(seed=0)
    assert obs in env.observation_space and obs["view"].shape == (256, 3, 3, 3)
    for _ in range(20):
        obs, r, _, _, info = env.step(env.action_space.sample())
    assert obs in env.observation_space and r.dtype == np.float64 and info["distance"].shape == (256,)


def test_seed_list_matches_single_envs():
    native = MemoryMaze2DVectorEnv(num_envs=3, mode="explore")
    obs, _ = native.reset(seed=[7, None, 9])
    single = gym.make("MemoryMaze2D-9x9-v2", mode="explore")
    for i, s in ((0, 7), (2, 9)):
        o, _ = single.reset(seed=s)
        assert np.array_equal(o["view"], obs["view"][i]) and np.array_equal(o["goal"], obs["goal"][i])


@pytest.mark.parametrize(
    "bad", [np.array([0, 1, 4]), np.array([0, -1, 2]), np.array([0.0, 1.0, 2.0]), np.array([0, 1]), [[0, 1, 2]]]
)
def test_invalid_actions_raise(bad):
    env = MemoryMaze2DVectorEnv(num_envs=3)
    env.reset(seed=0)
    with pytest.raises(InvalidAction, match="actions"):
        env.step(bad)


def test_bad_kwargs_raise():
    with pytest.raises(InvalidEnvArgument, match="colour"):
        MemoryMaze2DVectorEnv(num_envs=2, colour=1)
    with pytest.raises(InvalidEnvArgument, match="num_envs=0"):
        MemoryMaze2DVectorEnv(num_envs=0)
    with pytest.raises(InvalidEnvArgument, match="autoreset_mode"):
        MemoryMaze2DVectorEnv(num_envs=2, autoreset_mode="sometimes")
    with pytest.raises(InvalidEnvArgument, match="size=10"):
        MemoryMaze2DVectorEnv(num_envs=2, size=10)


def test_vector_render():
    env = MemoryMaze2DVectorEnv(num_envs=2, render_mode="rgb_array")
    env.reset(seed=0)
    frames = env.render()
    assert len(frames) == 2 and frames[0].shape == (144, 144, 3)
