import numpy as np
import pytest

from pomdp_plan_bench.data import (
    WindowBatch,
    WindowSampler,
    collect,
    find_card,
    load_arrays,
)
from pomdp_plan_bench.errors import InvalidEnvArgument


@pytest.fixture
def arrays(minari_root, cards):
    card = find_card("fake-train")
    collect(card, progress=False)
    return load_arrays(card.dataset_id)


def test_arrays_concatenate_every_episode(arrays):
    assert arrays.num_episodes == 10
    assert arrays.obs.shape == (10 * 41, 7) and arrays.obs.dtype == np.float32  # goal is int64 -> float32
    assert arrays.actions.shape == (400,) and arrays.actions.dtype == np.int64
    assert list(arrays.lengths) == [40] * 10
    assert arrays.hindsight.shape == (410, 6) and arrays.goal_field.shape == (410, 1)


def test_shapes_and_dtypes(arrays):
    batch = WindowSampler(arrays, context_length=12, plan_horizon=5, seed=0).sample(64)
    assert isinstance(batch, WindowBatch) and len(batch) == 64
    assert batch.context_obs.shape == (64, 12, 7) and batch.context_obs.dtype == np.float32
    assert batch.context_actions.shape == (64, 12) and batch.context_actions.dtype == np.int64
    assert batch.plan_obs.shape == (64, 5, 7) and batch.plan_actions.shape == (64, 5)
    assert batch.goal.shape == (64, 6) and batch.mask.shape == (64, 12) and batch.mask.dtype == bool


def test_windows_are_slices_of_one_episode(arrays):
    sampler = WindowSampler(arrays, context_length=30, plan_horizon=8, seed=1, min_context=1)
    episode, p = sampler.window_starts(500)
    batch = sampler.gather(episode, p)
    assert (p >= 1).all() and (p + 8 <= 40).all()
    for b in range(0, 500, 37):
        e, start = int(episode[b]), int(p[b])
        obs = arrays.obs[arrays.obs_offsets[e]:arrays.obs_offsets[e + 1]]
        act = arrays.actions[arrays.act_offsets[e]:arrays.act_offsets[e + 1]]
        np.testing.assert_array_equal(batch.plan_obs[b], obs[start:start + 8])
        np.testing.assert_array_equal(batch.plan_actions[b], act[start:start + 8])
        real = min(start, 30)
        assert batch.mask[b].sum() == real and batch.mask[b, 30 - real:].all()  # left-padded
        np.testing.assert_array_equal(batch.context_obs[b, 30 - real:], obs[start - real:start])
        np.testing.assert_array_equal(batch.context_actions[b, 30 - real:], act[start - real:start])
        assert not batch.context_obs[b, :30 - real].any() and not batch.context_actions[b, :30 - real].any()
        np.testing.assert_array_equal(batch.goal[b], obs[start + 8, 1:])  # hindsight: view at o_{p+H}


def test_padding_happens_near_the_episode_start(arrays):
    batch = WindowSampler(arrays, context_length=35, plan_horizon=4, seed=0).sample(300)
    assert (~batch.mask).any() and batch.mask[:, -1].all()
    # A mask is a run of False then a run of True, never interleaved.
    assert (np.diff(batch.mask.astype(int), axis=1) >= 0).all()


def test_seeded_and_reproducible(arrays):
    a = WindowSampler(arrays, 10, 4, seed=7).sample(32)
    b = WindowSampler(arrays, 10, 4, seed=7).sample(32)
    c = WindowSampler(arrays, 10, 4, seed=8).sample(32)
    for field in ("context_obs", "context_actions", "plan_obs", "plan_actions", "goal", "mask"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    assert not np.array_equal(a.plan_obs, c.plan_obs)


def test_goal_options(arrays):
    sampler = WindowSampler(arrays, 10, 4, seed=0, goal="dataset")
    episode, p = sampler.window_starts(20)
    batch = sampler.gather(episode, p)
    np.testing.assert_array_equal(batch.goal[:, 0], arrays.obs[arrays.obs_offsets[episode] + p, 0])
    assert WindowSampler(arrays, 10, 4, seed=0, goal="none").sample(3).goal.shape == (3, 0)


def test_bad_arguments(arrays):
    with pytest.raises(InvalidEnvArgument, match="plan_horizon=40"):
        WindowSampler(arrays, 10, 40)
    with pytest.raises(InvalidEnvArgument, match="goal='future'"):
        WindowSampler(arrays, 10, 4, goal="future")
    with pytest.raises(InvalidEnvArgument, match="min_context=11"):
        WindowSampler(arrays, 10, 4, min_context=11)


def test_uniform_over_windows(arrays):
    sampler = WindowSampler(arrays, 5, 4, seed=0, min_context=2)
    assert sampler.num_windows == 10 * (40 - 4 - 2 + 1)
    episode, p = sampler.window_starts(20000)
    assert p.min() == 2 and p.max() == 36
    counts = np.bincount(episode, minlength=10)
    assert counts.min() > 1700 and counts.max() < 2300


def test_from_dataset_equals_arrays(arrays, minari_root):
    import minari

    ds = minari.load_dataset("pomdp-plan-bench-test/fakecorridor/expert-train-v0")
    a = WindowSampler(arrays, 10, 4, seed=3).sample(16)
    b = WindowSampler.from_dataset(ds, 10, 4, seed=3).sample(16)
    np.testing.assert_array_equal(a.context_obs, b.context_obs)
    np.testing.assert_array_equal(a.goal, b.goal)
