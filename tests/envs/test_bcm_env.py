"""BlindColorMatchingEnv: API, blind sensing, grasping, errors, determinism, plan mode, render."""

import copy
import hashlib
import os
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
from pomdp_plan_bench.envs.bcm import observation as obsmod
from pomdp_plan_bench.envs.bcm import scene as scenemod
from pomdp_plan_bench.envs.bcm.configurations import enumerate_configurations, split_indices
from pomdp_plan_bench.envs.bcm.env import BlindColorMatchingEnv
from pomdp_plan_bench.envs.bcm.kinematics import JOINT_LIMITS, SPOT_AZIMUTHS, SPOT_XY, tool_down_ik
from pomdp_plan_bench.envs.bcm.scene import CUBE_JITTER_XY
from pomdp_plan_bench.errors import EnvClosed, EpisodeFinished, InvalidAction, InvalidEnvArgument
from pomdp_plan_bench.experts.bcm_expert import BcmExpert

WRAPPED_NOTICE = "different from the unwrapped version"


@pytest.fixture(scope="module")
def explore_env():
    env = BlindColorMatchingEnv(mode="explore", expose_state=True)
    yield env
    env.close()


def _tip_action(azimuth: float, radius: float, height: float, grasp: bool = False) -> np.ndarray:
    a = np.empty(8, dtype=np.float32)
    a[:7] = tool_down_ik(azimuth, radius, height) / JOINT_LIMITS
    a[7] = 1.0 if grasp else -1.0
    return np.clip(a, -1, 1)


def _hold(env, action: np.ndarray, steps: int):
    for _ in range(steps):
        out = env.step(action)
    return out


def test_spaces_are_exact_float32_boxes():
    blind = BlindColorMatchingEnv(mode="explore")
    full = BlindColorMatchingEnv(mode="explore", observation="mdp")
    assert blind.observation_space.shape == (22,) and full.observation_space.shape == (43,)
    for env in (blind, full):
        assert env.observation_space.dtype == np.float32
        assert env.action_space == gym.spaces.Box(-1.0, 1.0, (8,), np.float32)
        obs, _ = env.reset(seed=0)
        assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    np.testing.assert_allclose(blind.observation_space.high[:7], JOINT_LIMITS, rtol=1e-6)
    blind.close()
    full.close()


@pytest.mark.parametrize(
    "kwargs", [{"mode": "explore"}, {"mode": "explore", "observation": "mdp", "expose_state": True}]
)
def test_check_env_explore_mode_without_warnings(kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("BlindColorMatching-v0", render_mode="rgb_array", **kwargs).unwrapped)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gym.make("BlindColorMatching-v0", **kwargs))
    assert all(WRAPPED_NOTICE in str(w.message) for w in caught), [str(w.message) for w in caught]


@pytest.mark.integration  # over a few seconds: out of the unit tier
def test_check_env_plan_mode_without_warnings():
    # Plan mode runs the expert on every new reset (~1 s); gymnasium's checker resets six new
    # episodes, the same six the second time (seeded), which the env's cache of runs then serves.
    env = gym.make("BlindColorMatching-v0")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    assert all(WRAPPED_NOTICE in str(w.message) for w in caught), [str(w.message) for w in caught]


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"mode": "train"}, "mode"),
        ({"observation": "rgb"}, "observation"),
        ({"split": "val"}, "split"),
        ({"horizon": 0}, "horizon"),
        ({"horizon": 3000}, "horizon"),
        ({"horizon": 1.5}, "horizon"),
        ({"max_episode_steps": 1}, "max_episode_steps"),
        ({"render_mode": "video"}, "render_mode"),
        ({"expose_state": 1}, "expose_state"),
        ({"colour": "red"}, "colour"),
    ],
)
def test_bad_kwargs_raise_naming_the_argument(kwargs, word):
    with pytest.raises(InvalidEnvArgument, match=word):
        BlindColorMatchingEnv(**kwargs)


@pytest.mark.parametrize(
    "action",
    [
        np.zeros(7),
        np.zeros((1, 8)),
        np.full(8, np.nan),
        np.full(8, 1.5),
        "go",
        [0] * 9,
        "0.5",
        ["0.5"] * 8,
        np.zeros(8, complex),
        np.ones(8, bool),
        [True] * 8,
        None,
    ],
)
def test_bad_actions_raise_invalid_action(explore_env, action):
    explore_env.reset(seed=0)
    with pytest.raises(InvalidAction):
        explore_env.step(action)


def test_truncation_then_step_raises_episode_finished():
    env = BlindColorMatchingEnv(mode="explore", max_episode_steps=3, horizon=2)
    env.reset(seed=0)
    hold = _tip_action(0.0, 0.45, 0.35)
    assert env.step(hold)[3] is False
    assert env.step(hold)[3] is False
    _, reward, terminated, truncated, info = env.step(hold)
    assert (reward, terminated, truncated, info["placed"], info["step"]) == (0.0, False, True, 0, 3)
    with pytest.raises(EpisodeFinished):
        env.step(hold)
    env.close()


def test_reset_takes_configuration_seed_mod_n_and_jitters_from_the_seed(explore_env):
    train = split_indices("train")
    _, a = explore_env.reset(seed=5)
    _, b = explore_env.reset(seed=5 + len(train))
    assert a["state"]["configuration"] == b["state"]["configuration"] == train[5]
    assert not np.array_equal(a["state"]["cube_pos"], b["state"]["cube_pos"])  # other jitter
    config = enumerate_configurations()[train[5]]
    offsets = a["state"]["cube_pos"][:, :2] - SPOT_XY[list(config.cube_spots)]
    assert np.all(np.abs(offsets) <= CUBE_JITTER_XY)
    np.testing.assert_array_equal(a["state"]["tile_spots"], config.tile_spots)
    test_env = BlindColorMatchingEnv(mode="explore", split="test", expose_state=True)
    _, t = test_env.reset(seed=3)
    assert t["state"]["configuration"] == split_indices("test")[3] and t["state"]["configuration"] not in train
    test_env.close()


def test_hidden_state_only_when_asked():
    env = BlindColorMatchingEnv(mode="explore")
    _, info = env.reset(seed=0)
    assert "state" not in info and info["placed"] == 0
    assert "state" not in env.step(_tip_action(0.0, 0.45, 0.35))[4]
    env.close()


def test_blind_observation_senses_only_near_the_tip(explore_env):
    obs, info = explore_env.reset(seed=2)
    config = enumerate_configurations()[info["state"]["configuration"]]
    assert not obs[8:].any()  # at home: only the body
    tile_spot, tile_color = config.tile_spots[0], config.tile_colors[0]
    az = SPOT_AZIMUTHS[tile_spot]
    obs = _hold(explore_env, _tip_action(az, 0.6, 0.25), 90)[0]
    assert not obs[8:].any()  # high above a tile: nothing
    obs = _hold(explore_env, _tip_action(az, 0.6, 0.08), 45)[0]
    expected_floor = np.eye(4)[tile_color]
    np.testing.assert_array_equal(obs[obsmod.FLOOR], expected_floor)
    assert not obs[8:18].any()  # no cube on a tile
    cube_spot, cube_color = config.cube_spots[0], config.cube_colors[0]
    _hold(explore_env, _tip_action(az, 0.6, 0.25), 40)
    _hold(explore_env, _tip_action(SPOT_AZIMUTHS[cube_spot], 0.6, 0.25), 150)
    obs, _, _, _, info = _hold(explore_env, _tip_action(SPOT_AZIMUTHS[cube_spot], 0.6, 0.08), 45)
    np.testing.assert_array_equal(obs[obsmod.FLOOR], np.eye(4)[obsmod.FLOOR_BARE])
    np.testing.assert_array_equal(obs[obsmod.CUBE_COLOR], np.eye(3)[cube_color])
    np.testing.assert_allclose(obs[obsmod.CUBE_POS], info["state"]["cube_pos"][0], atol=1e-6)
    assert obs[obsmod.HELD] == 0.0


def test_suction_takes_hold_only_when_touching(explore_env):
    obs, info = explore_env.reset(seed=4)
    obs = _hold(explore_env, _tip_action(0.0, 0.45, 0.35, grasp=True), 20)[0]
    assert obs[obsmod.HELD] == 0.0  # signal on in the air: nothing
    config = enumerate_configurations()[info["state"]["configuration"]]
    x, y = info["state"]["cube_pos"][0][:2]
    az, r = np.arctan2(y, x), np.hypot(x, y)
    _hold(explore_env, _tip_action(az, r, 0.25), 150)
    _hold(explore_env, _tip_action(az, r, 0.07), 40)
    obs, _, _, _, info = _hold(explore_env, _tip_action(az, r, 0.055, grasp=True), 40)
    assert obs[obsmod.HELD] == 1.0 and info["state"]["held"] == 0
    obs, _, _, _, info = _hold(explore_env, _tip_action(az, r, 0.25, grasp=True), 40)
    assert info["state"]["cube_pos"][0][2] > 0.1  # lifted with the tip
    np.testing.assert_array_equal(obs[obsmod.CUBE_COLOR], np.eye(3)[config.cube_colors[0]])
    obs, _, _, _, info = _hold(explore_env, _tip_action(az, r, 0.25, grasp=False), 60)
    assert obs[obsmod.HELD] == 0.0 and info["state"]["cube_pos"][0][2] < 0.03  # released: it fell


def test_mdp_state_layout_matches_the_hidden_state():
    env = BlindColorMatchingEnv(mode="explore", observation="mdp", expose_state=True)
    obs, info = env.reset(seed=9)
    s = info["state"]
    assert obs.shape == (43,)
    np.testing.assert_allclose(obs[10:13], s["tip"], atol=1e-6)
    for i in range(3):
        b = 13 + 8 * i
        np.testing.assert_allclose(obs[b : b + 3], s["cube_pos"][i], atol=1e-6)
        assert obs[b + 7] == s["cube_colors"][i]
    floor = np.full(6, -1.0)
    floor[s["tile_spots"]] = s["tile_colors"]
    np.testing.assert_array_equal(obs[37:43], floor)
    assert not obs[7:10].any()
    env.close()


def _expert_digest(env, seed: int, steps: int) -> str:
    obs, info = env.reset(seed=seed)
    expert = BcmExpert()
    expert.reset(env, seed=seed)
    h = hashlib.sha256(obs.tobytes())
    for _ in range(steps):
        obs, *_ = env.step(expert.act(obs, info))
        h.update(obs.tobytes())
    return h.hexdigest()


DIGEST_CODE = """
import hashlib
from pomdp_plan_bench.envs.bcm.env import BlindColorMatchingEnv
from pomdp_plan_bench.experts.bcm_expert import BcmExpert
env = BlindColorMatchingEnv(mode="explore", observation="mdp")
obs, info = env.reset(seed=11)
expert = BcmExpert()
expert.reset(env, seed=11)
h = hashlib.sha256(obs.tobytes())
for _ in range(500):
    obs, *_ = env.step(expert.act(obs, info))
    h.update(obs.tobytes())
print(h.hexdigest())
"""


def test_runs_are_bit_identical_across_clients_resets_and_processes():
    fresh = _expert_digest(BlindColorMatchingEnv(mode="explore", observation="mdp"), 11, 500)
    reused = BlindColorMatchingEnv(mode="explore", observation="mdp")
    _expert_digest(reused, 3, 700)  # another episode first, with a grasp in it
    assert _expert_digest(reused, 11, 500) == fresh
    out = subprocess.run([sys.executable, "-c", DIGEST_CODE], check=True, capture_output=True, text=True)
    assert out.stdout.strip() == fresh
    assert out.stderr == ""  # pybullet's own prints are silenced
    reused.close()


@pytest.mark.integration  # over a few seconds: out of the unit tier
def test_plan_mode_context_is_the_expert_run_and_its_tail_solves():
    env = gym.make("BlindColorMatching-v0", expose_state=True)
    obs, info = env.reset(seed=6)
    ctx = info["context"]
    assert isinstance(ctx, Context)
    length = info["expert_steps"] - 192
    assert info["expert_solved"] and len(ctx) == length > 0
    assert ctx.observations.shape == (length, 22) and ctx.actions.shape == (length, 8)
    assert ctx.observations.dtype == ctx.actions.dtype == np.float32
    assert info["step"] == length and info["placed"] < 3
    # The same seed in explore mode, with the expert seeded as plan mode seeded it, is the same run.
    explore = BlindColorMatchingEnv(mode="explore")
    o, i = explore.reset(seed=6)
    expert = BcmExpert()
    expert.reset(explore, seed=info["expert_seed"])
    observations, actions = [o], []
    terminated = False
    while not terminated:
        a = expert.act(o, i)
        actions.append(a)
        o, r, terminated, truncated, i = explore.step(a)
        observations.append(o)
    assert len(actions) == info["expert_steps"]
    np.testing.assert_array_equal(env.unwrapped.expert_actions(), np.stack(actions))
    np.testing.assert_array_equal(np.stack(observations[:length]), ctx.observations)
    np.testing.assert_array_equal(np.stack(actions[:length]), ctx.actions)
    np.testing.assert_array_equal(observations[length], obs)
    # Playing the expert's last 192 actions solves it on the last one.
    for k, a in enumerate(actions[length:]):  # noqa: B007 (k is checked after the loop)
        obs, reward, terminated, truncated, info = env.step(a)
    assert (k, reward, terminated, truncated, info["placed"]) == (191, 1.0, True, False, 3)
    with pytest.raises(EpisodeFinished):
        env.step(actions[-1])
    # Again from the cached run (a restored checkpoint, no second expert episode): the same.
    obs2, info = env.reset(seed=6)
    np.testing.assert_array_equal(obs2, observations[length])
    for a in actions[length:]:
        obs, reward, terminated, truncated, info = env.step(a)
    assert (reward, terminated, info["step"]) == (1.0, True, len(actions))
    # A plan that does nothing is truncated after the horizon.
    obs, info = env.reset(seed=6)
    hold = np.append(obs[:7] / JOINT_LIMITS, -1.0).astype(np.float32)
    for _ in range(192):
        _, reward, terminated, truncated, info = env.step(hold)
    assert (reward, terminated, truncated) == (0.0, False, True)
    with pytest.raises(InvalidEnvArgument, match="plan"):
        explore.expert_actions()
    explore.close()
    env.close()


def test_plan_mode_mdp_context_has_43_columns():
    env = BlindColorMatchingEnv(observation="mdp", horizon=2500)
    obs, info = env.reset(seed=1)
    assert obs.shape == (43,) and info["context"].observations.shape == (max(info["expert_steps"] - 2500, 0), 43)
    env.close()


def test_render_rgb_array(explore_env):
    env = BlindColorMatchingEnv(mode="explore", render_mode="rgb_array")
    env.reset(seed=0)
    image = env.render()
    assert image.shape == (128, 128, 3) and image.dtype == np.uint8 and image.std() > 5
    assert explore_env.render() is None
    env.close()


def _rss() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _play(env, actions):
    """Observations and hidden states of `actions` played from where `env` is."""
    out = [env.step(a) for a in actions]
    return np.stack([o[0] for o in out]), [o[4]["state"]["cube_pos"] for o in out]


@pytest.mark.parametrize("mode, steps", [("explore", 300), pytest.param("plan", 60, marks=pytest.mark.slow)])
def test_pickle_and_deepcopy_replay_the_episode_exactly(mode, steps):
    env = gym.make("BlindColorMatching-v0", mode=mode, expose_state=True)
    obs, info = env.reset(seed=7)
    expert = BcmExpert()
    expert.reset(env.unwrapped, seed=7)
    for _ in range(steps):  # mid-episode; in explore mode past the first grasp
        obs, _, _, _, info = env.step(expert.act(obs, info))
    copies = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    assert all(
        c.unwrapped is not env.unwrapped and c.unwrapped._scene.client is not env.unwrapped._scene.client
        for c in copies
    )
    actions = np.random.default_rng(0).uniform(-1, 1, (30, 8)).astype(np.float32)
    expected, states = _play(env, actions)
    for c in copies:
        got, got_states = _play(c, actions)
        np.testing.assert_array_equal(got, expected)
        np.testing.assert_array_equal(np.stack(got_states), np.stack(states))
    # The generator was copied too: a seedless reset draws the same episode.
    np.testing.assert_array_equal(copies[0].reset()[0], env.reset()[0])
    for e in (env, *copies):
        e.close()


def test_close_then_reset_step_render_raise_env_closed_and_close_is_idempotent():
    env = BlindColorMatchingEnv(mode="explore", render_mode="rgb_array")
    with pytest.raises(EpisodeFinished, match="before the first reset"):
        env.render()
    env.reset(seed=0)
    env.close()
    env.close()
    for call in (lambda: env.reset(seed=0), lambda: env.step(np.zeros(8, np.float32)), env.render):
        with pytest.raises(EnvClosed, match="close"):
            call()
    copied = pickle.loads(pickle.dumps(env))  # a closed env copies as a closed env
    with pytest.raises(EnvClosed):
        copied.reset(seed=0)


@pytest.mark.integration  # over a few seconds: out of the unit tier
def test_rss_stays_bounded_over_thousands_of_resets(monkeypatch):
    # Bullet keeps a record per body made; the scene is renewed every SCENE_RENEW_LAYOUTS layouts.
    monkeypatch.setattr(scenemod, "SCENE_RENEW_LAYOUTS", 100)
    env = BlindColorMatchingEnv(mode="explore")
    first = env.reset(seed=3)[0]
    for i in range(500):
        env.reset(seed=i)
    before = _rss()
    for i in range(2000):
        env.reset(seed=i)
    growth = _rss() - before
    assert growth < 1_500_000, f"RSS grew {growth} bytes over 2,000 resets"  # ~5 MB without the renewal
    np.testing.assert_array_equal(env.reset(seed=3)[0], first)
    env.close()


def test_the_scalar_sensing_equals_the_array_formulas():
    def array_cube(tip, cube_pos, radius):
        d = np.linalg.norm(cube_pos - tip, axis=1)
        i = int(np.argmin(d))
        return i if d[i] < radius else -1

    def array_spot(tip, radius):
        d = np.sqrt(np.sum((SPOT_XY - tip[:2]) ** 2, axis=1) + tip[2] ** 2)
        s = int(np.argmin(d))
        return s if d[s] < radius else -1

    rng = np.random.default_rng(0)
    for _ in range(3000):
        tip = rng.uniform(-0.8, 0.8, 3)
        cubes = np.concatenate([rng.uniform(-0.8, 0.8, (3, 2)), rng.uniform(0, 0.2, (3, 1))], 1)
        radius = float(rng.uniform(0.05, 0.6))
        assert obsmod.sensed_cube(tip, cubes, radius) == array_cube(tip, cubes, radius)
        assert obsmod.sensed_spot(tip, radius) == array_spot(tip, radius)
    tie = np.array([[0.1, 0.0, 0.0], [0.1, 0.0, 0.0], [0.5, 0.5, 0.5]])
    assert obsmod.sensed_cube(np.zeros(3), tie, 1.0) == array_cube(np.zeros(3), tie, 1.0) == 0
    nan = np.array([[0.1, 0.0, 0.0], [np.nan, 0.0, 0.0], [0.5, 0.5, 0.5]])
    assert obsmod.sensed_cube(np.zeros(3), nan, 1.0) == array_cube(np.zeros(3), nan, 1.0) == -1
    assert obsmod.sensed_spot(np.array([0.6, 0.0, np.nan]), 1.0) == array_spot(np.array([0.6, 0.0, np.nan]), 1.0)
