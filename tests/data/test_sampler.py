import dataclasses

import numpy as np
import pytest

from pomdp_plan_bench.data import (
    EpisodeArrays,
    WindowBatch,
    WindowSampler,
    collect,
    find_card,
    load_arrays,
)
from pomdp_plan_bench.errors import InvalidDataArgument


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
        obs = arrays.obs[arrays.obs_offsets[e] : arrays.obs_offsets[e + 1]]
        act = arrays.actions[arrays.act_offsets[e] : arrays.act_offsets[e + 1]]
        np.testing.assert_array_equal(batch.plan_obs[b], obs[start : start + 8])
        np.testing.assert_array_equal(batch.plan_actions[b], act[start : start + 8])
        real = min(start, 30)
        assert batch.mask[b].sum() == real and batch.mask[b, 30 - real :].all()  # left-padded
        np.testing.assert_array_equal(batch.context_obs[b, 30 - real :], obs[start - real : start])
        np.testing.assert_array_equal(batch.context_actions[b, 30 - real :], act[start - real : start])
        assert not batch.context_obs[b, : 30 - real].any() and not batch.context_actions[b, : 30 - real].any()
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
    with pytest.raises(InvalidDataArgument, match="plan_horizon=40"):
        WindowSampler(arrays, 10, 40)
    with pytest.raises(InvalidDataArgument, match="goal='future'"):
        WindowSampler(arrays, 10, 4, goal="future")
    with pytest.raises(InvalidDataArgument, match="min_context=11"):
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


def goal_arrays() -> EpisodeArrays:
    """Two hand-made episodes of 20 steps: column 0 is the goal, 1-2 the view; the view equals the goal
    on the step the goal is reached, and that step already shows the next goal (explore mode)."""
    obs, act = [], []
    for reach in ([5, 11, 17], [8, 14]):
        goal, rows = 100, []
        for t in range(21):
            if t in reach:
                rows.append([goal + 1, goal, goal])  # standing on goal `goal`; the next one is drawn
                goal += 1
            else:
                rows.append([goal, t, -t])
        obs.append(np.array(rows, np.float32))
        act.append(np.arange(20) % 4)
    flat = np.concatenate(obs)
    return EpisodeArrays(
        flat,
        np.concatenate(act).astype(np.int64),
        np.array([0, 21, 42]),
        np.array([0, 20, 40]),
        flat[:, 1:],
        flat[:, :1],
        True,
        np.array([0]),
    )


def test_stop_at_goal_holds_the_plan_at_its_goal():
    arrays = goal_arrays()
    sampler = WindowSampler(arrays, 4, 8, seed=0, goal="dataset", stop_at_goal=True)
    batch = sampler.gather(np.array([0, 0, 1]), np.array([1, 12, 9]))
    # episode 0 from step 1: goal 100 is reached at step 5 (plan index 4)
    np.testing.assert_array_equal(batch.plan_mask[0], [True] * 4 + [False] * 4)
    np.testing.assert_array_equal(batch.plan_obs[0, :4], arrays.obs[1:5])
    np.testing.assert_array_equal(batch.plan_obs[0, 4:], [[100, 100, 100]] * 4)  # held, with its own goal
    np.testing.assert_array_equal(batch.plan_actions[0], arrays.actions[1:9])
    # from step 12 goal 102 is reached at 17 (index 5); episode 1 from 9: goal 101 at 14 (index 5)
    np.testing.assert_array_equal(batch.plan_mask[1], [True] * 5 + [False] * 3)
    np.testing.assert_array_equal(batch.plan_obs[1, 5:], [[102, 102, 102]] * 3)
    np.testing.assert_array_equal(batch.plan_obs[2, 5:], [[101, 101, 101]] * 3)
    assert (batch.plan_obs[:, :, 0] == batch.goal).all()  # the goal field never switches inside a plan
    # a plan that does not reach its goal is untouched
    far = sampler.gather(np.array([1]), np.array([0]))
    assert far.plan_mask.all() and np.array_equal(far.plan_obs[0], arrays.obs[21:29])
    assert WindowSampler(arrays, 4, 8, seed=0, goal="dataset").sample(5).plan_mask is None


def test_new_goal_plan_starts():
    arrays = goal_arrays()
    sampler = WindowSampler(arrays, 4, 3, seed=0, goal="dataset", plan_starts="new_goal")
    # new goals appear at 5, 11, 17 (ep 0) and 8, 14 (ep 1); all leave 3 plan steps
    assert sampler.num_windows == 5
    episode, p = sampler.window_starts(400)
    assert set(zip(episode.tolist(), p.tolist())) == {(0, 5), (0, 11), (0, 17), (1, 8), (1, 14)}
    batch = sampler.gather(episode, p)
    assert (batch.context_obs[:, -1, 0] != batch.goal[:, 0]).all()  # the goal changed at the plan start
    assert WindowSampler(arrays, 4, 8, seed=0, goal="dataset", plan_starts="new_goal").num_windows == 3
    # with empty contexts allowed, each episode's first step is a fresh goal too
    starts = WindowSampler(arrays, 4, 3, seed=0, goal="dataset", plan_starts="new_goal", min_context=0).window_starts(
        400
    )
    assert {(0, 0), (1, 0)} <= set(zip(*(x.tolist() for x in starts)))


def test_context_goal_plan_starts_keep_the_goals_the_context_saw():
    # one episode of 20 steps: column 0 the goal, column 1 the view (step t shows view t + 1)
    goals = [50] * 6 + [3] * 6 + [4] * 9  # new goals at 6 (view 3 was seen at step 2) and 12 (view 4 at 3)
    flat = np.array([[g, t + 1] for t, g in enumerate(goals)], np.float32)
    arrays = EpisodeArrays(
        flat,
        np.zeros(20, np.int64),
        np.array([0, 21]),
        np.array([0, 20]),
        flat[:, 1:],
        flat[:, :1],
        True,
        np.array([0]),
    )
    kw = dict(goal="dataset", seed=0)
    assert WindowSampler(arrays, 4, 3, plan_starts="new_goal", **kw).num_windows == 2
    # L = 4: the context of the start at 6 is steps 2-5 (views 3-6); that of 12 is 8-11 (views 9-12)
    sampler = WindowSampler(arrays, 4, 3, plan_starts="context_goal", **kw)
    episode, p = sampler.window_starts(100)
    assert set(p.tolist()) == {6}
    batch = sampler.gather(episode, p)
    assert ((batch.context_obs[:, :, 1] == batch.goal[:, :1]) & batch.mask).any(axis=1).all()
    # a longer context (L = 9: steps 3-11 for the start at 12) sees view 4 as well
    assert WindowSampler(arrays, 9, 3, plan_starts="context_goal", **kw).num_windows == 2


def test_episode_end_plan_starts_take_each_episodes_last_plan(arrays):
    sampler = WindowSampler(arrays, 10, 4, seed=0, plan_starts="episode_end")
    lengths = arrays.lengths.tolist()
    assert sampler.num_windows == sum(t - 4 >= 1 for t in lengths)
    episode, p = sampler.window_starts(400)
    assert set(zip(episode.tolist(), p.tolist())) == {(e, t - 4) for e, t in enumerate(lengths) if t - 4 >= 1}
    batch = sampler.gather(episode, p)
    last = arrays.act_offsets[episode + 1] - 1  # the flat index of each episode's last action
    np.testing.assert_array_equal(batch.plan_actions[:, -1], arrays.actions[last])
    # an episode shorter than min_context + H has no window (every episode here has 40 steps)
    assert WindowSampler(arrays, 40, 4, min_context=36, plan_starts="episode_end").num_windows == 10
    with pytest.raises(InvalidDataArgument, match="no episode is long enough"):
        WindowSampler(arrays, 40, 4, min_context=37, plan_starts="episode_end")


def test_goal_window_options_need_a_goal_field(arrays):
    with pytest.raises(InvalidDataArgument, match="stop_at_goal=True needs goal='dataset'"):
        WindowSampler(arrays, 10, 4, goal="hindsight", stop_at_goal=True)
    with pytest.raises(InvalidDataArgument, match="plan_starts='first'"):
        WindowSampler(arrays, 10, 4, plan_starts="first")
    no_goal = dataclasses.replace(goal_arrays(), goal_field=None, goal_columns=None)
    with pytest.raises(InvalidDataArgument, match="plan_starts='new_goal' needs observations with a goal field"):
        WindowSampler(no_goal, 4, 3, goal="none", plan_starts="new_goal")


def test_load_arrays_of_an_unbuilt_dataset_names_the_fix(minari_root):
    from pomdp_plan_bench.errors import DataSourceError

    with pytest.raises(DataSourceError, match="pomdp-bench collect"):
        load_arrays("pomdp-plan-bench/nothing-here/expert-v0")
