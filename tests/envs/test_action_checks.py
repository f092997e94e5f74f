"""The continuous-action check (`envs/action_checks.py`), through the public `step` of both envs that use it.

SMNIST (one value in [0, 1]) and BlindColorMatching (8 values in [-1, 1]) refuse the same kinds of
bad action with the same `InvalidAction` wording, accept a real array of the right shape of any
int or float dtype, and keep no reference to the caller's array.
"""

from __future__ import annotations

import copy
import re

import gymnasium as gym
import numpy as np
import pytest

import pomdp_plan_bench  # noqa: F401  (registers the ids)
from pomdp_plan_bench.envs.bcm.env import BlindColorMatchingEnv
from pomdp_plan_bench.errors import InvalidAction


@pytest.fixture(scope="module", params=["SMNIST", "BlindColorMatching"])
def family(request):
    """(env, a valid action, the env's name in the messages, the bounds as the messages write them)."""
    if request.param == "SMNIST":
        env = gym.make("SMNIST-v0", mode="explore").unwrapped
        yield env, np.array([0.25], np.float32), "SMNISTEnv", "[0, 1]"
    else:
        env = BlindColorMatchingEnv(mode="explore", max_episode_steps=10_000)
        yield env, np.append(np.zeros(7), -1.0).astype(np.float32), "BlindColorMatching", "[-1, 1]"
    env.close()


def _first(ok: np.ndarray, value: float) -> np.ndarray:
    """`ok` with its first entry set to `value` (float64)."""
    bad = ok.astype(np.float64)
    bad[0] = value
    return bad


@pytest.mark.parametrize(
    "make_bad,match",
    [
        (
            lambda ok: "0.5",
            r"is not made of real numbers \(dtype <U3; strings, bools and complex numbers are refused\)",
        ),
        (lambda ok: ok.astype(bool), r"is not made of real numbers \(dtype bool"),
        (lambda ok: ok.astype(complex), r"is not made of real numbers \(dtype complex128"),
        (lambda ok: None, r"is not made of real numbers \(dtype object"),
        (lambda ok: [[0.0], [0.0, 1.0]], r"is not a number or an array of numbers; expected"),
        (lambda ok: np.zeros(ok.size + 1, np.float32), r"action of shape \(\d+,\); expected"),
        (lambda ok: ok.reshape(1, -1), r"action of shape \(1, \d+\); expected"),
        (lambda ok: _first(ok, np.nan), r"has NaN or inf entries; every entry must be finite"),
        (lambda ok: _first(ok, np.inf), r"has NaN or inf entries"),
        (lambda ok: _first(ok, 1.5), r"has entries outside BOUNDS; .*clip"),
        (lambda ok: _first(ok, -1.5), r"has entries outside BOUNDS"),
    ],
)
def test_bad_actions_raise_invalid_action_worded_alike(family, make_bad, match):
    env, ok, name, bounds = family
    env.reset(seed=0)
    with pytest.raises(InvalidAction, match=f"^{name}: .*" + match.replace("BOUNDS", re.escape(bounds))) as caught:
        env.step(make_bad(ok))
    assert "\n" not in str(caught.value)  # one line, however long the action
    env.step(ok)  # a refused action changed nothing: the episode goes on


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.int64, np.uint8])
def test_a_real_array_of_the_right_shape_passes_whatever_its_dtype(family, dtype):
    env, ok, _, _ = family
    env.reset(seed=0)
    env.step(np.zeros(ok.shape, dtype=dtype))
    env.step(ok.tolist())  # a list of numbers too


def test_the_env_keeps_no_reference_to_the_callers_array(family):
    # A copy of the env replays the actions it was given: a caller that reuses its action array
    # between steps must not change the actions already taken.
    env, ok, _, _ = family
    env.reset(seed=3)
    buffer = _first(ok, 0.5)
    env.step(buffer)
    buffer[:] = 0.0
    twin = copy.deepcopy(env)
    np.testing.assert_array_equal(twin.step(ok)[0], env.step(ok)[0])
