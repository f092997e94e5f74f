"""No `TimeLimit` may silently cut a plan-mode episode (the scored task), or an explore-mode
episode of fixed length (an SMNIST pair, a dataset's episode), short.

A plan-mode `reset` looks for `gymnasium.wrappers.TimeLimit` wrappers of this env among its callers
(the frames above it on the stack) and raises InvalidEnvArgument if one would end the episode
before its `plan_step_limit`. The call stack is the only place an env can see them, because
Gymnasium never tells the env (checked against gymnasium 1.4's `envs/registration.py`):

* `gymnasium.make(id, max_episode_steps=N)` builds the env first, then sets
  `env.unwrapped.spec = EnvSpec(..., max_episode_steps=None)` (None on purpose, whatever N or the
  registered limit is; Gymnasium issues #615 and #871), then wraps PassiveEnvChecker, OrderEnforcing
  and the TimeLimit around it. Only the outer wrapper's `spec` has N, and no wrapper holds a link
  from the env outwards; so neither `self.spec` at the first `reset` nor a look at "the wrapper
  stack" from inside the env can find the limit.
* An `EnvSpec.additional_wrappers` entry (a check wrapper put outside the TimeLimit by `make`) makes
  `gymnasium.make_vec(id, vectorization_mode="vector_entry_point")` refuse the id, and would not see
  a TimeLimit a user wraps around the env (or around `gymnasium.make`'s env) themselves.
* The stack does see every TimeLimit of this env that is running this `reset`: `gymnasium.make`'s
  and `make_vec`'s ("sync" and "async" make their sub-envs with `make`), and a user's own TimeLimit
  around a directly constructed env or around any other wrapper, in whatever order. A directly
  constructed env with no TimeLimit has nothing to check.
  The native maze vector env gets `max_episode_steps` as a keyword from `make_vec` and checks it
  in its constructor (`envs/maze/vector_env.py`).
"""

from __future__ import annotations

import sys
from types import FrameType

import gymnasium as gym

from pomdp_plan_bench.errors import InvalidEnvArgument


def calling_time_limit(env: gym.Env) -> int | None:
    """The smallest `max_episode_steps` of the TimeLimit wrappers around `env` on the call stack."""
    frame: FrameType | None = sys._getframe(1)
    limits = []
    while frame is not None:
        caller = frame.f_locals.get("self")
        # Only wrappers of this env: a reset may run inside another env's (an oracle's twin).
        if isinstance(caller, gym.wrappers.TimeLimit) and caller.unwrapped is env:
            limits.append(caller._max_episode_steps)
        frame = frame.f_back
    return min(limits) if limits else None


def check_plan_time_limit(env: gym.Env, plan_steps: int) -> None:
    """InvalidEnvArgument if a TimeLimit calling `env.reset` would cut its `plan_steps`-step episode."""
    limit = calling_time_limit(env)
    if limit is not None and limit < plan_steps:
        raise InvalidEnvArgument(
            f"{type(env).__name__}: max_episode_steps={limit} would cut plan-mode episodes, which last up to {plan_steps} "
            f"steps after reset (the scored task); drop max_episode_steps, pass one >= {plan_steps}, or use "
            "mode='explore'."
        )


def check_explore_time_limit(env: gym.Env, episode_steps: int) -> None:
    """InvalidEnvArgument if a TimeLimit calling `env.reset` would cut its fixed `episode_steps`-step
    explore-mode episode (a registered limit fits the registered sizes, not a kwarg that grows them)."""
    limit = calling_time_limit(env)
    if limit is not None and limit < episode_steps:
        raise InvalidEnvArgument(
            f"{type(env).__name__}: max_episode_steps={limit} would cut explore-mode episodes, which last "
            f"{episode_steps} steps with these arguments (context, then plan); pass max_episode_steps >= "
            f"{episode_steps} to gymnasium.make, or the registered id whose sizes these are."
        )
