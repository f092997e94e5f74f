"""The SMNIST envs: API conformance, the context, determinism, the expert, the metrics, errors."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import pomdp_plan_bench  # noqa: F401  (registers the ids)
from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.envs.smnist import metrics
from pomdp_plan_bench.envs.smnist import mnist_source as ms
from pomdp_plan_bench.envs.smnist.env import ACTION_SCALE, SMNISTEnv
from pomdp_plan_bench.envs.smnist.pairs import superpose, upscale
from pomdp_plan_bench.errors import DataSourceError, EpisodeFinished, InvalidAction, InvalidEnvArgument
from pomdp_plan_bench.experts.base import make_expert
from pomdp_plan_bench.experts.smnist_expert import SMNISTExpert

IDS = {"SMNIST-v0": (28, 1568), "SMNIST-3.5k-v0": (42, 3528), "SMNIST-6.2k-v0": (56, 6272)}


def _run_plan(env, plan_fn):
    """Play one plan-mode episode with actions plan_fn(k) (target units) and return (return, final info)."""
    total = 0.0
    for k in range(env.unwrapped.plan_length):
        obs, r, term, trunc, info = env.step(np.array([plan_fn(k) / ACTION_SCALE], dtype=np.float32))
        total += r
        assert not trunc and term == (k == env.unwrapped.plan_length - 1)
    return total, info


@pytest.mark.parametrize("env_id", sorted(IDS))
@pytest.mark.parametrize("mode", ["plan", "explore"])
def test_check_env_without_warnings(env_id, mode):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(env_id, mode=mode).unwrapped)
        check_env(gym.make(env_id, mode=mode, render_mode="rgb_array").unwrapped)
        # check_env always warns that a made env is wrapped; any other warning fails.
        warnings.filterwarnings("ignore", message=".*is different from the unwrapped version")
        check_env(gym.make(env_id, mode=mode))


def test_check_env_pixel_subset_variant():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("SMNIST-6.2k-v0", pixel_subset=True).unwrapped)


@pytest.mark.parametrize("env_id", sorted(IDS))
def test_spaces_and_context_lengths(env_id):
    side, length = IDS[env_id]
    env = gym.make(env_id).unwrapped
    assert env.resolution == side and env.context_length == length and env.plan_length == 784
    assert env.action_space == gym.spaces.Box(0.0, 1.0, (1,), np.float32)
    assert env.observation_space["pixel"] == gym.spaces.Box(0.0, 1.0, (1,), np.float32)
    assert env.observation_space["phase"] == gym.spaces.Discrete(2)
    assert env.observation_space["step"] == gym.spaces.Discrete(length + 785)
    obs, info = env.reset(seed=0)
    ctx = info["context"]
    assert isinstance(ctx, Context) and len(ctx) == length
    assert ctx.observations["pixel"].shape == (length, 1) and ctx.observations["pixel"].dtype == np.float32
    np.testing.assert_array_equal(ctx.observations["step"], np.arange(length))
    assert not ctx.observations["phase"].any() and not ctx.actions.any() and ctx.actions.shape == (length, 1)
    assert obs["phase"] == 1 and obs["step"] == length and obs["pixel"][0] == 0.0


@pytest.mark.parametrize("env_id", sorted(IDS))
def test_context_holds_both_digits_and_target_is_their_sum(env_id):
    side, length = IDS[env_id]
    env = gym.make(env_id, expose_state=True).unwrapped
    _, info = env.reset(seed=11)
    state = info["state"]
    i, j = state["indices"]
    digits = env.images[[i, j]].astype(np.float32) / 255.0
    np.testing.assert_array_equal(state["labels"], ms.load_split("train").labels[[i, j]])
    pixels = info["context"].observations["pixel"][:, 0]
    np.testing.assert_allclose(pixels[: length // 2], upscale(digits[0], side).ravel(), atol=1e-6)
    np.testing.assert_allclose(pixels[length // 2 :], upscale(digits[1], side).ravel(), atol=1e-6)
    np.testing.assert_allclose(state["target"], (digits[0] + digits[1]).ravel(), atol=1e-6)
    assert state["target"].max() <= 2.0 and pixels.max() <= 1.0
    if side == 28:  # no resampling: the stream is the digits' pixels themselves
        np.testing.assert_allclose(pixels, digits.reshape(-1), atol=1e-7)


def test_seeded_determinism_and_seed_dependence():
    a, b = gym.make("SMNIST-3.5k-v0", expose_state=True), gym.make("SMNIST-3.5k-v0", expose_state=True)
    _, ia = a.reset(seed=7)
    _, ib = b.reset(seed=7)
    np.testing.assert_array_equal(ia["context"].observations["pixel"], ib["context"].observations["pixel"])
    np.testing.assert_array_equal(ia["state"]["indices"], ib["state"]["indices"])
    pairs = {tuple(a.reset(seed=s)[1]["state"]["indices"]) for s in range(20)}
    assert len(pairs) == 20
    # The next unseeded episode continues the seeded stream.
    np.testing.assert_array_equal(
        a.reset()[1]["state"]["indices"], (b.reset(seed=19), b.reset())[1][1]["state"]["indices"]
    )


def test_plan_context_equals_explore_rollout_of_the_expert():
    plan_env = gym.make("SMNIST-v0")
    _, info = plan_env.reset(seed=3)
    ctx = info["context"]
    env = gym.make("SMNIST-v0", mode="explore")
    obs, info = env.reset(seed=3)
    expert = make_expert(env)
    assert isinstance(expert, SMNISTExpert)
    expert.reset(env, seed=3)
    for t in range(len(ctx)):
        assert obs["phase"] == 0 and obs["step"] == t
        assert obs["pixel"][0] == ctx.observations["pixel"][t, 0]
        action = expert.act(obs, info)
        np.testing.assert_array_equal(action, ctx.actions[t])
        obs, r, term, trunc, info = env.step(action)
        assert r == 0.0 and not term
    assert obs["phase"] == 1 and obs["step"] == len(ctx)


@pytest.mark.parametrize("env_id", ["SMNIST-v0", "SMNIST-6.2k-v0"])
def test_expert_episode_is_perfect(env_id):
    env = gym.make(env_id, mode="explore")
    obs, info = env.reset(seed=5)
    expert = make_expert(env)
    expert.reset(env, seed=5)
    ret, steps, term = 0.0, 0, False
    while not term:
        obs, r, term, trunc, info = env.step(expert.act(obs, info))
        ret, steps = ret + r, steps + 1
    assert steps == env.unwrapped.total_steps and ret == 0.0
    assert info["plan_mse"] == 0.0 and info["plan_psnr"] == np.inf and info["pair_identified"] is True
    np.testing.assert_array_equal(info["plan"], info["target"])
    with pytest.raises(EpisodeFinished):
        env.step(np.zeros(1, np.float32))


def test_memoryless_mean_scores_far_below_a_perfect_plan():
    train_mean = metrics.mean_superposition(ms.load_split("train").images)
    env = gym.make("SMNIST-v0", split="test", expose_state=True)
    mean_mse, mean_psnr, mean_id, perfect_id = [], [], [], []
    for seed in range(15):
        _, info = env.reset(seed=seed)
        target = info["state"]["target"]
        ret, final = _run_plan(env, lambda k: float(train_mean[k]))
        assert ret == pytest.approx(-784 * final["plan_mse"], rel=1e-4)
        np.testing.assert_allclose(final["plan"], train_mean, atol=1e-6)
        mean_mse.append(final["plan_mse"])
        mean_psnr.append(final["plan_psnr"])
        mean_id.append(final["pair_identified"])
        env.reset(seed=seed)
        _, final = _run_plan(env, lambda k, target=target: float(target[k]))
        assert final["plan_mse"] == 0.0
        perfect_id.append(final["pair_identified"])
    # Measured on 200 test episodes: MSE 0.136, PSNR 14.8 dB, pair identification 1.5 % (chance 1 %).
    assert np.mean(mean_mse) > 0.08  # the mean superposition misses every stroke
    assert np.mean(mean_psnr) < 18.0  # a perfect plan has +inf
    assert np.mean(mean_id) <= 0.2 and np.mean(perfect_id) == 1.0


def test_final_info_distractors_come_from_the_split():
    env = gym.make("SMNIST-v0", split="test").unwrapped
    env.reset(seed=2)
    ep = env.episode
    assert ep.distractor_pairs.shape == (99, 2) and ep.distractor_pairs.max() < 1000
    # A plan equal to a distractor's superposition is not identified.
    other = superpose(env.images, ep.distractor_pairs[:1])[0]
    _, final = _run_plan(env, lambda k: float(other[k]))
    assert final["pair_identified"] is False


@pytest.mark.parametrize("split,size", [("train", 3600), ("validation", 400), ("test", 1000)])
def test_pairs_come_from_their_own_split(split, size):
    env = gym.make("SMNIST-v0", split=split, expose_state=True).unwrapped
    images = ms.load_split(split).images
    assert env.images.shape[0] == size
    for seed in range(5):
        _, info = env.reset(seed=seed)
        i, j = info["state"]["indices"]
        np.testing.assert_allclose(
            info["state"]["target"], (images[i].astype(np.float32) + images[j]).ravel() / 255.0, atol=1e-6
        )


def test_state_only_when_exposed_and_copied():
    env = gym.make("SMNIST-v0", mode="explore")
    _, info = env.reset(seed=0)
    assert "state" not in info and "context" not in info
    env = gym.make("SMNIST-v0", mode="explore", expose_state=True)
    _, info0 = env.reset(seed=0)
    _, _, _, _, info1 = env.step(np.zeros(1, np.float32))
    assert set(info0["state"]) == {"indices", "labels", "target"}
    assert not np.shares_memory(info0["state"]["target"], info1["state"]["target"])


def test_pixel_subset_variant():
    env = gym.make("SMNIST-6.2k-v0", pixel_subset=True, expose_state=True).unwrapped
    assert env.context_length == 1568 and env.observation_space["step"].n == 1568 + 785
    subset = env.subset
    assert subset.shape == (784,) and np.all(np.diff(subset) > 0)
    _, info = env.reset(seed=4)
    i, j = info["state"]["indices"]
    up = upscale(env.images[[i, j]].astype(np.float32) / 255.0, 56).reshape(2, -1)
    np.testing.assert_allclose(info["context"].observations["pixel"][:, 0], up[:, subset].ravel(), atol=1e-6)
    # Fixed per env configuration, independent of the episode seed; subset_seed changes it.
    env.reset(seed=99)
    np.testing.assert_array_equal(env.subset, gym.make("SMNIST-6.2k-v0", pixel_subset=True).unwrapped.subset)
    other = gym.make("SMNIST-6.2k-v0", pixel_subset=True, subset_seed=1, subset_size=100).unwrapped
    assert other.context_length == 200 and not np.array_equal(other.subset[:100], subset[:100])


@pytest.mark.parametrize("name, side", [("SMNIST-3.5k", 42), ("SMNIST-6.2k", 56)])
def test_subset_ids_are_the_pixel_subset_variant(name, side):
    registered = gym.make(f"{name}-Subset-v0", split="test")
    variant = gym.make(f"{name}-v0", split="test", pixel_subset=True)
    assert registered.unwrapped.resolution == side and registered.unwrapped.context_length == 1568
    a, b = registered.reset(seed=5)[1]["context"], variant.reset(seed=5)[1]["context"]
    np.testing.assert_array_equal(a.observations["pixel"], b.observations["pixel"])
    assert registered.spec.max_episode_steps == registered.unwrapped.total_steps + 1


def test_invalid_actions_rejected():
    env = gym.make("SMNIST-v0").unwrapped
    env.reset(seed=0)
    for bad in (
        np.array([np.nan], np.float32),
        np.array([1.5], np.float32),
        np.array([-0.1], np.float32),
        np.zeros(2, np.float32),
        "x",
        None,
        "0.5",
        0.5 + 0j,
        np.array([0.5 + 0j]),
        True,
        np.array([True]),
        [[0.5], [0.5, 1]],
    ):
        with pytest.raises(InvalidAction):
            env.step(bad)
    env.step(0.5)  # a scalar is accepted
    env.step(np.array([[0.5]])[0])


def test_step_before_reset():
    with pytest.raises(EpisodeFinished, match="reset"):
        gym.make("SMNIST-v0").unwrapped.step(np.zeros(1, np.float32))


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"colour": 1}, "colour"),
        ({"resolution": 27}, "resolution=27"),
        ({"resolution": 42.0}, "resolution=42.0"),
        ({"resolution": True}, "resolution=True"),
        ({"mode": "online"}, "mode='online'"),
        ({"split": "dev"}, "split='dev'"),
        ({"subset_size": 100}, "pixel_subset=True"),
        ({"subset_seed": 3}, "pixel_subset=True"),
        ({"pixel_subset": True, "resolution": 28, "subset_size": 785}, "subset_size=785"),
        ({"pixel_subset": "yes"}, "pixel_subset='yes'"),
        ({"expose_state": 1}, "expose_state=1"),
        ({"render_mode": "video"}, "render_mode='video'"),
        ({"mnist_dir": 5}, "mnist_dir=5"),
    ],
)
def test_bad_kwargs_raise_clear_errors(kwargs, match):
    with pytest.raises(InvalidEnvArgument, match=match):
        SMNISTEnv(**kwargs)


def test_bad_mnist_folder(tmp_path, monkeypatch):
    with pytest.raises(DataSourceError, match="t10k-images-idx3-ubyte"):
        gym.make("SMNIST-v0", mnist_dir=str(tmp_path))
    monkeypatch.setenv(ms.MNIST_DIR_ENV, str(tmp_path / "absent"))
    with pytest.raises(DataSourceError, match="absent"):
        gym.make("SMNIST-v0")


def test_env_on_an_idx_folder(tmp_path):
    rng = np.random.default_rng(0)
    for part, n in (("train", 50), ("t10k", 30)):
        ms.write_idx(tmp_path / f"{part}-images-idx3-ubyte", rng.integers(0, 256, (n, 28, 28)))
        ms.write_idx(tmp_path / f"{part}-labels-idx1-ubyte", np.arange(n) % 10)
    env = gym.make("SMNIST-v0", mnist_dir=tmp_path, split="test", expose_state=True).unwrapped
    assert env.images.shape[0] == 30
    _, info = env.reset(seed=0)
    assert info["state"]["indices"].max() < 30


def test_render_shows_progress():
    env = gym.make("SMNIST-3.5k-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (112, 4 * 112 + 12, 3) and frame.dtype == np.uint8
    plan_panel = frame[:, -112:]
    assert (plan_panel == [40, 40, 90]).all(axis=-1).all()  # nothing emitted yet
    _run_plan(env, lambda k: 2.0)
    assert (env.render()[:, -112:] == 255).all()
