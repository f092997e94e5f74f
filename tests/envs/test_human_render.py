"""render_mode="human": each family shows its rgb_array frame in a pygame window after every reset and step.

The windows open on SDL's dummy video driver (tests/conftest.py), so nothing appears and no display is
needed; what the window holds is read back with pygame.surfarray. Without pygame, making a human-mode
env fails at once, naming the install command (simulated by hiding the module).
"""

from __future__ import annotations

import copy
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import pomdp_plan_bench  # noqa: F401
from pomdp_plan_bench.envs.bcm.env import BlindColorMatchingEnv
from pomdp_plan_bench.envs.maze.env import MemoryMaze2DEnv
from pomdp_plan_bench.envs.smnist.env import SMNISTEnv
from pomdp_plan_bench.envs.window import scale_factor
from pomdp_plan_bench.errors import InvalidEnvArgument, MissingDependency

MAZE = "MemoryMaze2D-9x9-v2"
# (id, kwargs, an action that keeps the episode going for a few steps, window size)
CASES = [
    (MAZE, {"mode": "explore"}, 3, (576, 576)),
    ("SMNIST-v0", {}, np.zeros(1, np.float32), (460, 112)),
    ("BlindColorMatching-v0", {"mode": "explore"}, np.zeros(8, np.float32), (640, 640)),
]
CLASSES = {MAZE: MemoryMaze2DEnv, "SMNIST-v0": SMNISTEnv, "BlindColorMatching-v0": BlindColorMatchingEnv}


@pytest.fixture
def pygame(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    return pytest.importorskip("pygame")


def _window(pygame) -> np.ndarray:
    """What the window shows, as an (H, W, 3) uint8 image."""
    return pygame.surfarray.array3d(pygame.display.get_surface()).transpose(1, 0, 2)


def _scaled(frame: np.ndarray) -> np.ndarray:
    k = scale_factor(*frame.shape[:2])
    return np.repeat(np.repeat(frame, k, axis=0), k, axis=1)


@pytest.mark.parametrize(("env_id", "kwargs", "action", "size"), CASES, ids=[c[0] for c in CASES])
def test_human_mode_shows_every_reset_and_step_in_a_window(env_id, kwargs, action, size, pygame):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # native: no "HumanRendering wrapper is being applied" notice
        env = gym.make(env_id, render_mode="human", **kwargs)
    assert not isinstance(env, gym.wrappers.HumanRendering) and env.unwrapped.render_mode == "human"
    assert "human" in env.metadata["render_modes"]
    twin = gym.make(env_id, render_mode="rgb_array", **kwargs)  # the frames the window must show
    try:
        env.reset(seed=3)
        twin.reset(seed=3)
        for step in range(3):
            assert pygame.display.get_surface().get_size() == size
            assert np.array_equal(_window(pygame), _scaled(twin.render())), f"step {step}"
            assert pygame.display.get_caption()[0].startswith(f"{env_id}  step {env.unwrapped._t}")
            env.step(action)
            twin.step(action)
        assert env.render() is None  # human mode draws; it returns no frame
        assert np.array_equal(_window(pygame), _scaled(twin.render()))
    finally:
        env.close()
        twin.close()
    assert not pygame.display.get_init()  # close() closed the window


def test_a_copy_of_a_human_env_gets_its_own_window(pygame):
    env = MemoryMaze2DEnv(render_mode="human", mode="explore")
    env.reset(seed=0)
    twin = copy.deepcopy(env)
    assert twin._window is not env._window and not twin._window.is_open
    twin.step(1)  # opens the (one, shared) pygame display again, fine
    assert twin._window.is_open
    twin.close()
    env.close()


def test_no_display_is_one_clear_error(pygame, monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "no-such-video-driver")
    env = MemoryMaze2DEnv(render_mode="human")
    with pytest.raises(MissingDependency, match="could not open a window.*render_mode='rgb_array'"):
        env.reset(seed=0)
    env.close()


@pytest.mark.parametrize("env_id", list(CLASSES))
def test_without_pygame_a_human_env_is_refused_at_once_naming_the_install(env_id, monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)  # `import pygame` now raises ImportError
    install = r'pip install pygame \(or, in a clone of the suite: pip install "\.\[human\]"\)'
    with pytest.raises(MissingDependency, match=install) as raised:
        gym.make(env_id, render_mode="human")
    assert isinstance(raised.value, gym.error.DependencyNotInstalled)  # what gymnasium's own envs raise
    with pytest.raises(MissingDependency, match=install):
        CLASSES[env_id](render_mode="human")
    env = gym.make(env_id, render_mode="rgb_array")  # the other modes never need pygame
    env.close()


def test_the_native_vector_env_has_no_human_mode():
    with pytest.raises(InvalidEnvArgument, match=r"gymnasium.make\(id, render_mode='human'\)"):
        gym.make_vec(MAZE, 2, vectorization_mode="vector_entry_point", render_mode="human")
    vec = gym.make_vec(MAZE, 2, vectorization_mode="vector_entry_point")
    assert "human" not in vec.metadata["render_modes"]
