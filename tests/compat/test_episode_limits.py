"""Every id declares max_episode_steps; no TimeLimit may cut a plan-mode episode or an SMNIST pair."""

from __future__ import annotations

import gymnasium as gym
import pytest
from gymnasium.envs.registration import load_env_creator

import pomdp_plan_bench
from pomdp_plan_bench.errors import InvalidEnvArgument

MAZE = "MemoryMaze2D-9x9-v2"


@pytest.mark.parametrize("entry", pomdp_plan_bench.ENTRIES, ids=lambda e: e.id)
def test_every_id_sets_max_episode_steps(entry) -> None:
    steps = gym.spec(entry.id).max_episode_steps
    assert isinstance(steps, int) and steps > 0


@pytest.mark.parametrize("env_id", ["MemoryMaze2D-9x9-v2", "MemoryMaze2D-15x15-v1", "SMNIST-v0"])
def test_registered_limit_is_the_longest_default_episode(env_id: str) -> None:
    """The spec's limit is the explore-mode length, so the TimeLimit never ends an episode early."""
    env = gym.make(env_id, mode="explore")
    limit = gym.spec(env_id).max_episode_steps
    base = env.unwrapped
    # SMNIST terminates on its last step: one more, so the TimeLimit never marks it truncated too.
    own = base.params.episode_length if hasattr(base, "params") else base.total_steps + 1
    assert limit == own
    assert gym.make(env_id).unwrapped.plan_step_limit < limit


@pytest.mark.parametrize(("env_id", "needed"), [(MAZE, 64), ("SMNIST-v0", 784), ("BlindColorMatching-v0", 192)])
def test_a_short_time_limit_on_plan_mode_is_refused(env_id: str, needed: int) -> None:
    env = gym.make(env_id, max_episode_steps=needed - 1)
    with pytest.raises(InvalidEnvArgument, match=f"max_episode_steps={needed - 1}.*{needed}"):
        env.reset(seed=0)


@pytest.mark.parametrize(("env_id", "needed"), [(MAZE, 64), ("SMNIST-v0", 784)])
def test_a_long_enough_time_limit_is_accepted(env_id: str, needed: int) -> None:
    gym.make(env_id, max_episode_steps=needed).reset(seed=0)


def test_the_registered_limit_leaves_a_terminated_episode_untruncated() -> None:
    env = gym.make("SMNIST-v0", mode="explore")
    env.reset(seed=0)
    action = env.action_space.low
    for _ in range(env.unwrapped.total_steps - 1):
        env.step(action)
    _, _, terminated, truncated, _ = env.step(action)
    assert terminated and not truncated


def test_a_short_time_limit_is_fine_in_explore_mode() -> None:
    env = gym.make(MAZE, mode="explore", max_episode_steps=3)
    env.reset(seed=0)
    truncated = [env.step(0)[3] for _ in range(3)]
    assert truncated == [False, False, True]


@pytest.mark.parametrize(
    ("env_id", "kwargs"), [("SMNIST-v0", {"resolution": 42}), ("SMNIST-3.5k-Subset-v0", {"pixel_subset": False})]
)
def test_a_kwarg_that_lengthens_an_smnist_episode_past_the_registered_limit_is_refused(env_id, kwargs) -> None:
    # 3,528 context pixels + 784 plan pixels: the registered limit (2,353) would end the episode in its context.
    with pytest.raises(InvalidEnvArgument, match="explore-mode episodes, which last 4312 steps"):
        gym.make(env_id, mode="explore", **kwargs).reset(seed=0)
    gym.make(env_id, mode="explore", max_episode_steps=4313, **kwargs).reset(seed=0)


def test_vector_envs_refuse_a_short_plan_limit_too() -> None:
    with pytest.raises(InvalidEnvArgument, match="max_episode_steps=5"):
        gym.make_vec(MAZE, 2, vectorization_mode="vector_entry_point", max_episode_steps=5)
    with pytest.raises(InvalidEnvArgument, match="max_episode_steps=5"):
        gym.make_vec(MAZE, 2, vectorization_mode="sync", max_episode_steps=5).reset(seed=0)


def test_vector_env_truncates_explore_episodes_at_max_episode_steps() -> None:
    vec = gym.make_vec(MAZE, 2, vectorization_mode="vector_entry_point", mode="explore", max_episode_steps=3)
    vec.reset(seed=0)
    truncated = [bool(vec.step([0, 0])[3].all()) for _ in range(3)]
    assert truncated == [False, False, True]


def _direct(env_id: str) -> gym.Env:
    """The env class of `env_id` constructed directly, with the id's kwargs (no gymnasium.make, no wrapper)."""
    spec = gym.spec(env_id)
    return load_env_creator(spec.entry_point)(**spec.kwargs)


@pytest.mark.parametrize(("env_id", "needed"), [(MAZE, 64), ("SMNIST-v0", 784), ("BlindColorMatching-v0", 192)])
def test_a_users_own_time_limit_is_checked_however_it_is_wrapped(env_id: str, needed: int) -> None:
    """The env never learns of a TimeLimit (gymnasium.make's or a user's): the plan-mode reset finds it."""
    short = f"max_episode_steps={needed - 1}.*{needed}"
    for wrap in (
        lambda: gym.wrappers.TimeLimit(_direct(env_id), needed - 1),  # around the bare env
        lambda: gym.wrappers.TimeLimit(gym.make(env_id), needed - 1),  # around make's own stack
        lambda: gym.wrappers.RecordEpisodeStatistics(gym.wrappers.TimeLimit(_direct(env_id), needed - 1)),
    ):
        env = wrap()
        with pytest.raises(InvalidEnvArgument, match=short):
            env.reset(seed=0)
        env.close()
    # The spec's own TimeLimit and a second, longer one of the user's: the shortest counts.
    env = gym.wrappers.TimeLimit(gym.make(env_id, max_episode_steps=needed - 1), 10 * needed)
    with pytest.raises(InvalidEnvArgument, match=short):
        env.reset(seed=0)
    env.close()


def test_a_long_enough_or_absent_time_limit_passes_however_the_env_is_made() -> None:
    _direct(MAZE).reset(seed=0)  # constructed directly: no TimeLimit, nothing to check
    gym.wrappers.TimeLimit(_direct(MAZE), 64).reset(seed=0)
    env = gym.wrappers.TimeLimit(_direct(MAZE), 3)  # wrapping checks nothing: the check is at reset
    env.unwrapped.reset(seed=0)  # and a reset that the TimeLimit does not run is not cut by it


def test_a_time_limit_of_another_env_on_the_stack_does_not_count() -> None:
    """A plan-mode env reset inside another env's reset (an oracle's twin) is not cut by that env's TimeLimit."""

    class ResetsAPlanEnvToo(gym.Wrapper):
        def __init__(self, env: gym.Env, other: gym.Env) -> None:
            super().__init__(env)
            self.other = other

        def reset(self, **kwargs):
            self.other.reset(seed=0)
            return super().reset(**kwargs)

    explore = gym.make(MAZE, mode="explore", max_episode_steps=-1).unwrapped
    gym.wrappers.TimeLimit(ResetsAPlanEnvToo(explore, _direct(MAZE)), 5).reset(seed=0)


def test_async_vector_envs_refuse_a_short_plan_limit_too() -> None:
    vec = gym.make_vec(MAZE, 2, vectorization_mode="async", max_episode_steps=5)
    try:
        with pytest.raises(InvalidEnvArgument, match="max_episode_steps=5"):
            vec.reset(seed=0)
    finally:
        vec.close(terminate=True)
