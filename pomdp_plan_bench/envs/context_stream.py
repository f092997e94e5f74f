"""`ContextStream`: the scored task as one online-RL episode, the burn-in streamed as its first steps.

POPGym-style: a plan-mode env's `reset` hands the burn-in over in `info["context"]`, which an RL
policy never sees through `step`. Wrapped, `reset` returns the context's first observation and each
of the next L - 1 steps the following one (the action is ignored: the expert acted then; reward 0),
step L returns the observation the plan starts from, and from there on steps go to the env. A
recurrent policy trained on it sees exactly what `RecurrentPolicyAgent` feeds it when scored.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym

from pomdp_plan_bench.errors import InvalidEnvArgument


def observation_at(observations: Any, i: int) -> Any:
    """Step `i` of a context's observations (a dict of (L, ...) arrays, or one (L, ...) array)."""
    if isinstance(observations, dict):
        return {key: value[i] for key, value in observations.items()}
    return observations[i]


class ContextStream(gym.Wrapper):
    """Streams a plan-mode env's burn-in context as the first observations of each episode.

    `info["context_step"]` is True for the streamed steps, False from the plan's first observation on.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        suite_env: Any = env.unwrapped  # a suite env: it has plan_step_limit (None in mode='explore')
        if suite_env.plan_step_limit is None:
            raise InvalidEnvArgument(
                f"ContextStream: {env.unwrapped.spec.id if env.unwrapped.spec else env} is in "
                "mode='explore', which has no context to stream; make it with mode='plan'."
            )
        self._context: Any = None
        self._k = 0  # the next context step to return
        self._start: tuple[Any, dict] | None = None  # the plan's first observation and reset info

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        obs, info = self.env.reset(seed=seed, options=options)
        info = dict(info)
        self._context = info.pop("context")
        self._start = (obs, info)
        if len(self._context) == 0:
            return obs, {**info, "context_step": False}
        self._k = 1
        return observation_at(self._context.observations, 0), {"context_step": True}

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict]:
        if self._start is not None and self._k < len(self._context):
            self._k += 1
            return observation_at(self._context.observations, self._k - 1), 0.0, False, False, {"context_step": True}
        if self._start is not None:  # the context is over: the plan starts from the reset observation
            obs, info = self._start
            self._start = None
            return obs, 0.0, False, False, {**info, "context_step": False}
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, {**info, "context_step": False}
