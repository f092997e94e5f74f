"""An expert episode as numpy arrays, and rolling one out of an env step by step.

`Episode` holds exactly what one Minari episode group holds: T+1 observations (the reset
observation, then one per step), T actions, rewards, terminations and truncations, and the
infos with T+1 entries (the reset info first), of which only the hidden state `info["state"]`
is kept (for probing; the envs put it there with expose_state=True).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from pomdp_plan_bench.experts.base import Expert


@dataclass
class Episode:
    """One episode's arrays, in Minari's layout."""

    seed: int
    observations: Any  # (T+1, ...) array, or a dict of (T+1, ...) arrays for a Dict space
    actions: np.ndarray  # (T, ...)
    rewards: np.ndarray  # (T,) float64
    terminations: np.ndarray  # (T,) bool
    truncations: np.ndarray  # (T,) bool
    state: dict  # key -> (T+1, ...) hidden state at each observation

    @property
    def num_steps(self) -> int:
        return len(self.rewards)


def _stack(items: list, space: gym.Space) -> Any:
    if isinstance(space, gym.spaces.Dict):
        return {k: _stack([x[k] for x in items], space.spaces[k]) for k in space.spaces}
    return np.asarray(np.stack([np.asarray(x) for x in items]), dtype=space.dtype)


def _stack_state(states: list[Any]) -> dict:
    if not states or states[0] is None:
        return {}
    return {k: np.stack([np.asarray(s[k]) for s in states]) for k in sorted(states[0])}


def rollout(env: gym.Env, expert: Expert, seed: int, episode_length: int) -> Episode:
    """Play the expert in `env` (mode="explore") for at most `episode_length` steps.

    The episode is cut (truncated) at `episode_length` if the env has not ended it.
    """
    obs, info = env.reset(seed=seed)
    expert.reset(env, seed=seed)
    observations, states = [obs], [info.get("state")]
    actions, rewards, terms, truncs = [], [], [], []
    for t in range(episode_length):
        action = expert.act(obs, info)
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        states.append(info.get("state"))
        actions.append(action)
        rewards.append(reward)
        terms.append(bool(terminated))
        truncs.append(bool(truncated) or (t == episode_length - 1 and not terminated))
        if terminated or truncated:
            break
    return Episode(
        seed=seed,
        observations=_stack(observations, env.observation_space),
        actions=_stack(actions, env.action_space),
        rewards=np.asarray(rewards, dtype=np.float64),
        terminations=np.asarray(terms, dtype=bool),
        truncations=np.asarray(truncs, dtype=bool),
        state=_stack_state(states),
    )
