"""Stable-Baselines3 trains on every family with its default policy for the space, no wrapper of ours."""

from __future__ import annotations

import gymnasium as gym
import pytest

import pomdp_plan_bench  # noqa: F401  (registers the ids)

sb3 = pytest.importorskip("stable_baselines3")
from stable_baselines3.common.env_checker import check_env  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402

# Explore mode: the online-RL shape of each task; the maze in the flat layout SB3 takes as vectors.
FAMILIES = {
    "MemoryMaze2D-9x9-v2": {"mode": "explore", "episode_length": 64, "obs_format": "flat_float"},
    "SMNIST-v0": {"mode": "explore"},
    "BlindColorMatching-v0": {"mode": "explore"},
}


def _policy(space: gym.Space, recurrent: bool) -> str:
    """SB3's default policy for the space (MultiInputLstmPolicy / MlpLstmPolicy for RecurrentPPO)."""
    kind = "MultiInput" if isinstance(space, gym.spaces.Dict) else "Mlp"
    return f"{kind}{'Lstm' if recurrent else ''}Policy"


def _train(algo, env_id: str, steps: int, **kwargs):
    venv = make_vec_env(env_id, n_envs=2, env_kwargs=FAMILIES[env_id], seed=0)
    policy = _policy(venv.observation_space, recurrent=algo is not sb3.PPO)
    model = algo(
        policy, venv, n_steps=steps // 2, batch_size=min(steps, 128), n_epochs=1, seed=0, device="cpu", **kwargs
    )
    model.learn(steps)
    return model


@pytest.mark.parametrize("env_id", ["MemoryMaze2D-9x9-v2", "SMNIST-v0"])
def test_sb3_check_env_passes(env_id: str) -> None:
    check_env(gym.make(env_id, **FAMILIES[env_id]).unwrapped, warn=False)


@pytest.mark.parametrize("env_id", list(FAMILIES))
def test_ppo_default_policy_trains(env_id: str) -> None:
    model = _train(sb3.PPO, env_id, 256)
    assert model.num_timesteps >= 256
    assert "NatureCNN" not in repr(model.policy.features_extractor)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", list(FAMILIES))
def test_ppo_trains_a_few_thousand_steps(env_id: str) -> None:
    assert _train(sb3.PPO, env_id, 4096).num_timesteps >= 4096


@pytest.mark.slow
@pytest.mark.parametrize("env_id", list(FAMILIES))
def test_recurrent_ppo_trains_a_few_thousand_steps(env_id: str) -> None:
    sb3_contrib = pytest.importorskip("sb3_contrib")
    model = _train(sb3_contrib.RecurrentPPO, env_id, 2048, policy_kwargs={"lstm_hidden_size": 32})
    assert model.num_timesteps >= 2048
